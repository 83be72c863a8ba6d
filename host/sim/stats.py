"""Calibration statistics of a session's RSSI, and the check against real sessions.

Per node: the RSSI's standard deviation, the fraction of consecutive rows on
which the value changes, the correlation of the target's camera distance with
the node's RSSI, and the lag-1 autocorrelation. All depend on the row
interval (a value held over 102.4 ms beacons repeats on most 50 ms ticks but
rarely on 1 s rows), so a simulated session is compared with a real one only
after resampling it to the real session's interval: the tick value at those
times, as a slower logger would have seen it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from host.core.session import Session, TickTable

STAT_NAMES = ("std_db", "change_fraction", "corr_distance", "lag1_autocorr")
BAND_WIDENING = 0.2  # each end of the real [min, max] widened by this fraction of the span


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
class SessionStats:
    name: str
    row_interval_s: float
    nodes: tuple[NodeStats, ...]

    def to_dict(self) -> dict:
        return asdict(self)


def row_interval_s(table: TickTable) -> float:
    return float(np.median(np.diff(table.t_s))) if len(table) > 1 else float("nan")


def resample(table: TickTable, interval_s: float) -> TickTable:
    """The table's row in force at t0, t0 + interval, ... (the latest row at or before)."""
    times = np.arange(table.t_s[0], table.t_s[-1] + 1e-9, interval_s)
    idx = np.searchsorted(table.t_s, times + 1e-9, side="right") - 1
    return TickTable(t_s=times, node_ids=table.node_ids, rssi_dbm=table.rssi_dbm[idx],
                     age_s=table.age_s[idx], distance_m=table.distance_m[idx],
                     x_m=table.x_m[idx], y_m=table.y_m[idx])


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 3 or np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def node_stats(table: TickTable, node_id: int, role: str) -> NodeStats:
    x = table.rssi_dbm[:, table.column(node_id)].astype(np.float64)
    valid = np.isfinite(x)
    v = x[valid]
    both = valid & np.isfinite(table.distance_m)
    return NodeStats(
        node_id=node_id,
        role=role,
        rows=int(valid.sum()),
        std_db=float(np.std(v)) if len(v) else float("nan"),
        change_fraction=float(np.mean(np.diff(v) != 0)) if len(v) > 1 else float("nan"),
        corr_distance=_corr(table.distance_m[both], x[both]),
        lag1_autocorr=_corr(v[:-1], v[1:]),
    )


def table_stats(name: str, table: TickTable, roles: dict[int, str]) -> SessionStats:
    return SessionStats(name, row_interval_s(table),
                        tuple(node_stats(table, n, roles[n]) for n in table.node_ids))


def session_stats(session: Session, interval_s: float | None = None) -> SessionStats:
    table = session.ticks if interval_s is None else resample(session.ticks, interval_s)
    roles = {n.node_id: n.role for n in session.meta.nodes}
    return table_stats(session.name, table, roles)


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


def bands(real: list[SessionStats]) -> dict[tuple[str, str], tuple[float, float]]:
    """Per (role, statistic): the [min, max] over the real sessions' nodes, each end widened.

    Pooled by role, as the data set's README states its figures ("each
    reference node's [RSSI changes] on 1-17 % of rows"): a reference node's
    statistics depend on where it stands that day, not on its id.
    """
    pooled: dict[tuple[str, str], list[float]] = {}
    for session in real:
        for n in session.nodes:
            for stat in STAT_NAMES:
                value = getattr(n, stat)
                if np.isfinite(value):
                    pooled.setdefault((n.role, stat), []).append(value)
    out = {}
    for key, values in pooled.items():
        lo, hi = min(values), max(values)
        pad = BAND_WIDENING * (hi - lo)
        out[key] = (lo - pad, hi + pad)
    return out


def check_against(sim: Session, real_stats: list[SessionStats]) -> list[BandCheck]:
    """Every statistic of `sim`, at each real session's row interval, against the bands."""
    limits = bands(real_stats)
    intervals = sorted({round(s.row_interval_s, 3) for s in real_stats})
    checks = []
    for interval in intervals:
        stats = session_stats(sim, interval)
        for n in stats.nodes:
            for stat in STAT_NAMES:
                if (n.role, stat) in limits:
                    lo, hi = limits[(n.role, stat)]
                    checks.append(BandCheck(n.node_id, n.role, stat, interval,
                                            getattr(n, stat), lo, hi))
    return checks


def format_stats(stats: SessionStats) -> str:
    lines = [f"{stats.name}  (row interval {stats.row_interval_s:.3f} s)",
             f"  {'node':>4} {'rows':>7} {'std_db':>7} {'changes':>8} {'corr_d':>7} {'lag1':>7}"]
    for n in stats.nodes:
        lines.append(f"  {n.node_id:>4} {n.rows:>7} {n.std_db:>7.2f} {n.change_fraction:>8.3f} "
                     f"{n.corr_distance:>7.3f} {n.lag1_autocorr:>7.3f}")
    return "\n".join(lines)
