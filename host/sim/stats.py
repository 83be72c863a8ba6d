"""Calibration statistics of a session, computed identically for real and simulated ones.

Per node: the RSSI's standard deviation, the fraction of consecutive rows on
which the value changes, the correlation of the target's camera distance with
the node's RSSI, and the lag-1 autocorrelation. For the target's own link
(what a distance model learns from): the correlation of distance with the path
loss (-dBm), the path-loss exponent fitted to -dBm against 10 log10 d, the
distance's autocorrelation half-life (how fast the robot sweeps its range) and
the distance range covered, and the lag at which the distance correlates best
with the path loss (the heading term of the target's antenna makes the RSSI lead
the camera in one real session and lag it in another). Distance is the camera's,
median-filtered over 11 rows as the authors and our training do, so that a
camera glitch does not count as a position.

The change fraction and lag-1 autocorrelation depend on the row interval (a
value held over 102.4 ms beacons repeats on most 50 ms ticks but rarely on 1 s
rows), so a simulated session is resampled to the real 0.12 s interval (the
tick value in force at those times, as the authors' logger saw it) and those
two, with the half-life and the lead or lag, are compared with the two 0.12 s
real sessions only.
Every statistic is per session: nothing is pooled over sessions.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from host.core.camera_file import read_camera
from host.core.session import CAMERA_FILE, Session, TickTable
from host.estimation.lag import correlation, lag_curve, peak_lag
from host.estimation.model_input import in_force
from host.sim.heading_stats import GRID_S, HeadingStats, format_heading, heading_at, heading_stats

STAT_NAMES = ("std_db", "change_fraction", "corr_distance", "lag1_autocorr")
LINK_STAT_NAMES = ("link_corr", "exponent", "half_life_s", "distance_lo_m", "distance_hi_m",
                   "peak_lag_s")
# Compared with real sessions at the same row interval only.
INTERVAL_DEPENDENT = frozenset({"change_fraction", "lag1_autocorr", "half_life_s", "peak_lag_s"})
DISTANCE_KERNEL = 11  # rows; the authors' median filter on the camera distance
CALIBRATION_INTERVAL_S = 0.12  # the row interval of the real sessions 31-05_2 and 31-05_3
# Issue 12's acceptance for the target link: the real sessions' range with each end moved
# out by a quarter of its value, as the issue measured it.
ACCEPTANCE = {"link_corr": (0.25, 0.70), "exponent": (1.45, 2.50)}
WIDENING = 0.25  # every other band: each end of the real [min, max] moved out by this share


@dataclass(frozen=True)
class NodeStats:
    node_id: int
    role: str
    rows: int
    std_db: float
    change_fraction: float
    corr_distance: float
    lag1_autocorr: float


@dataclass(frozen=True)
class LinkStats:
    """The target link: is the path-loss law visible, and does the robot cover the arena?"""

    node_id: int
    link_corr: float  # correlation of distance with -dBm (positive: weaker when farther)
    exponent: float  # slope of -dBm against 10 log10 d
    half_life_s: float  # lag at which the distance autocorrelation first drops below 0.5
    distance_lo_m: float  # 1st percentile of the distance
    distance_hi_m: float  # 99th percentile
    # Lag (s) of the largest corr(d(t), -dBm(t + lag)): > 0 the RSSI lags the camera,
    # < 0 it leads it (what a causal estimator can and cannot follow); and that correlation.
    peak_lag_s: float = float("nan")
    peak_corr: float = float("nan")


@dataclass(frozen=True)
class SessionStats:
    name: str
    row_interval_s: float
    nodes: tuple[NodeStats, ...]
    link: LinkStats | None = None
    # Row times assigned, not measured (the authors' sorted files): every figure in
    # seconds (half-life, lags) is approximate, and labelled so.
    approximate_times: bool = False
    # The rows' nominal interval, which the bands group sessions by: the median step the
    # session's metadata states where its times are approximate, else row_interval_s.
    nominal_row_s: float = float("nan")
    heading: HeadingStats | None = None  # where the session has the robot's heading

    @property
    def grouping_interval_s(self) -> float:
        return self.nominal_row_s if np.isfinite(self.nominal_row_s) else self.row_interval_s

    def to_dict(self) -> dict:
        return asdict(self)


def row_interval_s(table: TickTable) -> float:
    return float(np.median(np.diff(table.t_s))) if len(table) > 1 else float("nan")


def resample(table: TickTable, interval_s: float) -> TickTable:
    """The table's row in force at t0, t0 + interval, ... (the latest row at or before)."""
    times = np.arange(table.t_s[0], table.t_s[-1] + 1e-9, interval_s)
    idx = in_force(table.t_s, times)
    return TickTable(t_s=times, node_ids=table.node_ids, rssi_dbm=table.rssi_dbm[idx],
                     age_s=table.age_s[idx], distance_m=table.distance_m[idx],
                     x_m=table.x_m[idx], y_m=table.y_m[idx])


def filtered_distance(distance_m: np.ndarray, kernel: int = DISTANCE_KERNEL) -> np.ndarray:
    """Running median over `kernel` rows (edges padded), gaps (NaN) filled from neighbours."""
    d = np.asarray(distance_m, dtype=np.float64)
    known = np.flatnonzero(np.isfinite(d))
    if len(known) == 0:
        return d
    d = np.interp(np.arange(len(d)), known, d[known])
    half = kernel // 2
    padded = np.pad(d, half, mode="edge")
    return np.median(np.lib.stride_tricks.sliding_window_view(padded, kernel), axis=1)


def node_stats(table: TickTable, node_id: int, role: str,
               distance: np.ndarray | None = None) -> NodeStats:
    x = table.rssi_dbm[:, table.column(node_id)].astype(np.float64)
    d = filtered_distance(table.distance_m) if distance is None else distance
    valid = np.isfinite(x)
    v = x[valid]
    both = valid & np.isfinite(d)
    return NodeStats(
        node_id=node_id,
        role=role,
        rows=int(valid.sum()),
        std_db=float(np.std(v)) if len(v) else float("nan"),
        change_fraction=float(np.mean(np.diff(v) != 0)) if len(v) > 1 else float("nan"),
        corr_distance=correlation(d[both], x[both]),
        lag1_autocorr=correlation(v[:-1], v[1:]),
    )


def half_life_s(distance: np.ndarray, interval_s: float) -> float:
    """Lag (s) at which the autocorrelation of the distance first drops below 0.5."""
    d = distance[np.isfinite(distance)]
    if len(d) < 3 or np.std(d) == 0:
        return float("nan")
    centred = d - d.mean()
    spectrum = np.fft.rfft(centred, 2 * len(centred))
    ac = np.fft.irfft(np.abs(spectrum) ** 2)[: len(centred)]
    below = np.flatnonzero(ac / ac[0] < 0.5)
    return float(below[0] * interval_s) if len(below) else float("nan")


def _link_series(table: TickTable, node_id: int, distance: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(filtered distance, path loss -dBm, rows where both count) of the node's link."""
    d = filtered_distance(table.distance_m) if distance is None else distance
    loss = -table.rssi_dbm[:, table.column(node_id)].astype(np.float64)
    return d, loss, np.isfinite(loss) & np.isfinite(d) & (d > 0.05)


def link_lag_curve(table: TickTable, node_id: int, distance: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """corr(d(t), -dBm(t + lag)) against the lag (host.estimation.lag.lag_curve), over the rows
    link_stats counts: its peak is `peak_lag_s`."""
    d, loss, ok = _link_series(table, node_id, distance)
    return lag_curve(np.where(ok, d, np.nan), np.where(ok, loss, np.nan),
                     row_interval_s(table))


def link_stats(table: TickTable, node_id: int, distance: np.ndarray | None = None) -> LinkStats:
    d, loss, ok = _link_series(table, node_id, distance)
    if ok.sum() < 3:
        nan = float("nan")
        return LinkStats(node_id, nan, nan, nan, nan, nan, nan, nan)
    level = 10.0 * np.log10(d[ok])
    exponent = float(np.polyfit(level, loss[ok], 1)[0]) if np.std(level) > 0 else float("nan")
    lo, hi = np.percentile(d[np.isfinite(d)], [1, 99])
    interval = row_interval_s(table)
    lag_s, lag_corr = peak_lag(np.where(ok, d, np.nan), np.where(ok, loss, np.nan), interval)
    return LinkStats(node_id, correlation(d[ok], loss[ok]), exponent, half_life_s(d, interval),
                     float(lo), float(hi), lag_s, lag_corr)


def table_stats(name: str, table: TickTable, roles: dict[int, str],
                target: int | None) -> SessionStats:
    """Every node's statistics, and the link statistics of `target` (None: no link)."""
    d = filtered_distance(table.distance_m)
    link = link_stats(table, target, d) if target is not None else None
    return SessionStats(name, row_interval_s(table),
                        tuple(node_stats(table, n, roles[n], d) for n in table.node_ids), link)


def session_target(session: Session, table: TickTable) -> int | None:
    """The node whose link is the target's: the simulator's truth_target, else the node
    with the role "target"."""
    target = session.meta.extra.get("truth_target") if session.meta.extra else None
    if target in table.node_ids:
        return target
    roles = {n.node_id: n.role for n in session.meta.nodes}
    return next((n for n in table.node_ids if roles.get(n) == "target"), None)


def camera_heading(session: Session) -> tuple[np.ndarray, np.ndarray] | None:
    """(times, heading deg) of the session's camera.csv, None where it has no heading."""
    path = session.path / CAMERA_FILE
    if not path.is_file():
        return None
    samples = read_camera(path)
    heading = np.array([c.heading_deg for c in samples], dtype=np.float64)
    if not np.isfinite(heading).any():
        return None
    return np.array([c.t_s for c in samples], dtype=np.float64), heading


def session_heading_stats(session: Session,
                          camera: tuple[np.ndarray, np.ndarray | None] | None = None
                          ) -> HeadingStats | None:
    """host.sim.heading_stats on the session resampled to its 0.12 s grid; `camera`:
    (times, heading) where the session is not on disk (a simulation in memory)."""
    camera = camera if camera is not None else camera_heading(session)
    target = session_target(session, session.ticks)
    if camera is None or target is None or len(session.ticks) < 2:
        return None
    frame_t, frame_heading = camera
    if frame_heading is None:  # a simulated track without a marker
        return None
    grid = resample(session.ticks, GRID_S)
    return heading_stats(grid, heading_at(grid.t_s, frame_t, frame_heading), target,
                         filtered_distance(grid.distance_m), session.meta.approximate_times)


def session_stats(session: Session, interval_s: float | None = None,
                  camera: tuple[np.ndarray, np.ndarray | None] | None = None
                  ) -> SessionStats:
    table = session.ticks if interval_s is None else resample(session.ticks, interval_s)
    roles = {n.node_id: n.role for n in session.meta.nodes}
    stats = table_stats(session.name, table, roles, session_target(session, table))
    approximate = session.meta.approximate_times and interval_s is None
    return replace(stats, approximate_times=session.meta.approximate_times,
                   nominal_row_s=session.meta.tick_s if approximate else float("nan"),
                   heading=session_heading_stats(session, camera))


@dataclass(frozen=True)
class BandCheck:
    node_id: int
    role: str
    stat: str
    interval_s: float
    value: float
    low: float
    high: float

    @property
    def ok(self) -> bool:
        return bool(self.low <= self.value <= self.high)


def _widen(values: list[float], stat: str) -> tuple[float, float]:
    lo, hi = min(values), max(values)
    if stat == "lag1_autocorr":  # the rule applies to the decorrelation per row, 1 - rho
        a, b = 1.0 - hi, 1.0 - lo
        return 1.0 - b * (1.0 + WIDENING), 1.0 - a * (1.0 - WIDENING)
    return lo - abs(lo) * WIDENING, hi + abs(hi) * WIDENING


def _same_interval(a: float, b: float) -> bool:
    return abs(a - b) <= 0.1 * max(a, b)


def bands(real: list[SessionStats], interval_s: float = CALIBRATION_INTERVAL_S
          ) -> dict[tuple[str, str], tuple[float, float]]:
    """Per (role, statistic): the real sessions' [min, max], each end moved out by a quarter
    of its value (ACCEPTANCE for the target link's correlation and exponent).

    Statistics that depend on the row interval use only the real sessions at
    `interval_s`; the others use every real session. Per node statistics take
    the range over the nodes of that role (a reference node's figures depend on
    where it stands that day, not on its id), each node's figure one session's.
    """
    pooled: dict[tuple[str, str], list[float]] = {}
    for session in real:
        here = _same_interval(session.grouping_interval_s, interval_s)
        for n in session.nodes:
            for stat in STAT_NAMES:
                value = getattr(n, stat)
                if np.isfinite(value) and (here or stat not in INTERVAL_DEPENDENT):
                    pooled.setdefault((n.role, stat), []).append(value)
        if session.link is not None:
            for stat in LINK_STAT_NAMES:
                value = getattr(session.link, stat)
                if np.isfinite(value) and (here or stat not in INTERVAL_DEPENDENT):
                    pooled.setdefault(("target", stat), []).append(value)
    out = {key: _widen(values, key[1]) for key, values in pooled.items()}
    for stat, band in ACCEPTANCE.items():
        out[("target", stat)] = band
    return out


def check_stats(stats: SessionStats, limits: dict[tuple[str, str], tuple[float, float]]
                ) -> list[BandCheck]:
    checks = []
    for n in stats.nodes:
        for stat in STAT_NAMES:
            if (n.role, stat) in limits:
                lo, hi = limits[(n.role, stat)]
                checks.append(BandCheck(n.node_id, n.role, stat, stats.row_interval_s,
                                        getattr(n, stat), lo, hi))
    if stats.link is not None:
        for stat in LINK_STAT_NAMES:
            if ("target", stat) in limits:
                lo, hi = limits[("target", stat)]
                checks.append(BandCheck(stats.link.node_id, "target", stat,
                                        stats.row_interval_s, getattr(stats.link, stat), lo, hi))
    return checks


def check_against(sim: Session, real_stats: list[SessionStats],
                  interval_s: float = CALIBRATION_INTERVAL_S) -> list[BandCheck]:
    """Every statistic of `sim`, resampled to the real 0.12 s interval, against the bands."""
    return check_stats(session_stats(sim, interval_s), bands(real_stats, interval_s))


def _lag_words(lag_s: float) -> str:
    if not np.isfinite(lag_s):
        return "(no lag found)"
    if lag_s == 0:
        return "in step"
    return f"{abs(lag_s):.0f} s {'behind' if lag_s > 0 else 'ahead of'} the camera"


def format_stats(stats: SessionStats) -> str:
    approx = (f"; times approximate (rows spaced evenly, nominal {stats.nominal_row_s:g} s): "
              f"every figure in seconds is approximate" if stats.approximate_times else "")
    lines = [f"{stats.name}  (row interval {stats.row_interval_s:.3f} s{approx})",
             f"  {'node':>4} {'rows':>7} {'std_db':>7} {'changes':>8} {'corr_d':>7} {'lag1':>7}"]
    for n in stats.nodes:
        lines.append(f"  {n.node_id:>4} {n.rows:>7} {n.std_db:>7.2f} {n.change_fraction:>8.3f} "
                     f"{n.corr_distance:>7.3f} {n.lag1_autocorr:>7.3f}")
    if stats.link is not None:
        k = stats.link
        lines.append(f"  target link {k.node_id}: corr(d, -dBm) {k.link_corr:+.3f}, exponent "
                     f"{k.exponent:+.2f}, distance half-life {k.half_life_s:.1f} s, "
                     f"range {k.distance_lo_m:.2f}-{k.distance_hi_m:.2f} m, "
                     f"best corr {k.peak_corr:+.3f} with the RSSI {_lag_words(k.peak_lag_s)}"
                     + (" (approximate times)" if stats.approximate_times else ""))
    if stats.heading is not None:
        lines.append(format_heading(stats.heading))
    return "\n".join(lines)
