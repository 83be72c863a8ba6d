"""How much of the target's RSSI the robot's heading explains, the same for real and
simulated sessions (issue 22).

Regressions of the target's path loss (|dBm|) per session, on the rows of a
uniform 0.12 s grid (the value in force at each time, as `stats.resample`):

- distance alone: 10 log10 d (d the camera distance, median-filtered over 11 rows);
- plus three harmonics of the heading (cos kθ, sin kθ, k = 1..3): the target
  antenna's and the robot body's pattern as the robot turns;
- plus a smooth x, y field instead (a polynomial of total degree 4): whatever a
  place does to the link (shadowing, furniture), which a heading term sampled
  lane by lane could otherwise pass for;
- plus both.

The heading term's std is that of the fitted harmonics in the distance + heading
fit; the RSSI's best lag against the camera (host.estimation.lag) is read before and
after subtracting it. Every figure is one session's: nothing is pooled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.core.session import TickTable
from host.estimation.lag import peak_lag

HARMONICS = 3
FIELD_DEGREE = 4
GRID_S = 0.12  # the real 0.12 s sessions' row interval: every session is resampled to it
# A session is "moving" when the robot covers at least this much per minute on average
# (camera path over 10 s steps); pos1 hardly moves and has no band.
MOVING_M_PER_MIN = 0.3
# The moving-session bands, from issue 22's figures on the authors' three moving raw logs
# (R² gains 0.36, 0.50, 0.08; heading term 3.3, 3.7, 3.0 dB; lag after 0, 6, 10 s).
BANDS = {"heading_gain": (0.05, 0.55), "heading_std_db": (2.5, 4.5),
         "abs_lag_after_s": (0.0, 12.0)}
# The real figures (issue 22: the authors' raw logs, router at (0, 137.6) cm), per session:
# R² alone, + heading, + field, + both, heading term std dB, lag before -> after s.
REAL_FIGURES = (
    ("31-05_2", 0.24, 0.60, 0.43, 0.67, 3.3, -36.0, 0.0),
    ("31-05_3", 0.11, 0.61, 0.18, 0.63, 3.7, 66.0, 6.0),
    ("a third 0.12 s session", 0.63, 0.71, 0.69, 0.77, 3.0, 18.0, 10.0),
    ("pos1 (hardly moves)", 0.09, 0.12, 0.21, 0.22, 1.3, float("nan"), float("nan")),
)


@dataclass(frozen=True)
class HeadingStats:
    rows: int
    r2_distance: float
    r2_heading: float  # distance + heading harmonics
    r2_field: float  # distance + smooth x, y field
    r2_both: float
    heading_std_db: float
    lag_s: float  # best corr(d(t), loss(t + lag)): > 0 the RSSI runs behind the camera
    lag_after_s: float  # the same with the heading term subtracted from the loss
    moving: bool
    approximate_times: bool = False

    @property
    def heading_gain(self) -> float:
        return self.r2_heading - self.r2_distance

    @property
    def abs_lag_after_s(self) -> float:
        return abs(self.lag_after_s)

    def outside(self) -> list[str]:
        """The band figures outside their bands (moving sessions only)."""
        if not self.moving:
            return []
        # A lag is a whole number of 0.12 s rows: 100 of them are 12 s, not 12.000000000002.
        return [f"{k} {getattr(self, k):.2f}" for k, (lo, hi) in BANDS.items()
                if not lo - 1e-6 <= getattr(self, k) <= hi + 1e-6]


def harmonics(heading_deg: np.ndarray, count: int = HARMONICS) -> np.ndarray:
    theta = np.radians(heading_deg)
    return np.column_stack([f(k * theta) for k in range(1, count + 1) for f in (np.cos, np.sin)])


def smooth_field(x: np.ndarray, y: np.ndarray, degree: int = FIELD_DEGREE) -> np.ndarray:
    """Monomials x^i y^j, 1 <= i + j <= degree, of x and y scaled to [-1, 1]."""
    def scaled(v: np.ndarray) -> np.ndarray:
        span = np.ptp(v)
        return (v - v.min()) * 2.0 / span - 1.0 if span > 0 else np.zeros_like(v)

    u, w = scaled(x), scaled(y)
    return np.column_stack([u ** i * w ** (n - i) for n in range(1, degree + 1)
                            for i in range(n + 1)])


def _fit(y: np.ndarray, *blocks: np.ndarray) -> tuple[float, np.ndarray]:
    """(R², coefficients) of least squares with an intercept first."""
    design = np.column_stack([np.ones(len(y)), *blocks])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    residual = y - design @ coef
    total = float(np.sum((y - y.mean()) ** 2))
    return (1.0 - float(np.sum(residual ** 2)) / total if total > 0 else float("nan")), coef


def _moving(x: np.ndarray, y: np.ndarray, interval_s: float) -> bool:
    step = max(1, int(round(10.0 / interval_s)))
    px, py = x[::step], y[::step]
    ok = np.isfinite(px) & np.isfinite(py)
    if ok.sum() < 2:
        return False
    travelled = float(np.sum(np.hypot(np.diff(px[ok]), np.diff(py[ok]))))
    minutes = (ok.sum() - 1) * step * interval_s / 60.0
    return bool(travelled / minutes >= MOVING_M_PER_MIN)


def heading_stats(table: TickTable, heading_deg: np.ndarray, target: int,
                  distance: np.ndarray, approximate_times: bool = False
                  ) -> HeadingStats | None:
    """The regressions on `table`'s rows (uniform, GRID_S apart); `heading_deg` and the
    filtered `distance` on the same rows. None where fewer than 50 rows have everything."""
    loss = -table.rssi_dbm[:, table.column(target)].astype(np.float64)
    ok = (np.isfinite(loss) & np.isfinite(distance) & (distance > 0.05)
          & np.isfinite(heading_deg) & np.isfinite(table.x_m) & np.isfinite(table.y_m))
    if ok.sum() < 50:
        return None
    y = loss[ok]
    level = 10.0 * np.log10(distance[ok])
    turn = harmonics(heading_deg[ok])
    place = smooth_field(table.x_m[ok], table.y_m[ok])
    r2_d, _ = _fit(y, level)
    r2_h, coef = _fit(y, level, turn)
    r2_f, _ = _fit(y, level, place)
    r2_b, _ = _fit(y, level, turn, place)
    term = np.full(len(loss), np.nan)
    term[ok] = turn @ coef[2:]
    interval = float(np.median(np.diff(table.t_s)))
    d = np.where(ok, distance, np.nan)
    lag, _ = peak_lag(d, np.where(ok, loss, np.nan), interval)
    lag_after, _ = peak_lag(d, loss - term, interval)
    return HeadingStats(int(ok.sum()), r2_d, r2_h, r2_f, r2_b, float(np.std(term[ok])), lag,
                        lag_after, _moving(table.x_m, table.y_m, interval), approximate_times)


def heading_at(t_s: np.ndarray, camera_t_s: np.ndarray, camera_heading_deg: np.ndarray
               ) -> np.ndarray:
    """The heading in force at each time (the latest camera frame with one at or before
    it; NaN before the first)."""
    known = np.isfinite(camera_heading_deg)
    ct, ch = camera_t_s[known], camera_heading_deg[known]
    if not len(ct):
        return np.full(len(t_s), np.nan)
    idx = np.searchsorted(ct, t_s + 1e-9, side="right") - 1
    return np.where(idx >= 0, ch[np.maximum(idx, 0)], np.nan)


def format_heading(h: HeadingStats) -> str:
    approx = " (times approximate)" if h.approximate_times else ""
    band = ("" if not h.moving else
            "; inside the moving-session bands" if not h.outside() else
            f"; OUTSIDE the moving-session bands: {', '.join(h.outside())}")
    return (f"  heading ({h.rows} rows{', moving' if h.moving else ', hardly moving'}): R² "
            f"distance {h.r2_distance:.2f}, + heading {h.r2_heading:.2f}, + x,y field "
            f"{h.r2_field:.2f}, + both {h.r2_both:.2f}; heading term std "
            f"{h.heading_std_db:.1f} dB; RSSI lag {h.lag_s:+.0f} s -> {h.lag_after_s:+.0f} s "
            f"without the heading term{approx}{band}")
