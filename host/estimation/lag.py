"""How far one series runs ahead of or behind another: the lag of their best correlation.

The authors' target RSSI correlates best with the camera distance some 30 s away
from it, ahead in one session and behind in another (docs/simulator.md); an
estimate smoothed by a filter runs behind its input. Both are read with the same
search: the lag (s) that maximises corr(a(t), b(t + lag)), > 0 when b runs behind a.
"""

from __future__ import annotations

import numpy as np

# Searched over lags up to this, in steps of PEAK_LAG_STEP_S: longer than the real leads
# and lags (30-40 s), shorter than half of the authors' sweep (~120 s), so a sweep's
# next pass is not mistaken for a lag.
PEAK_LAG_MAX_S = 90.0
PEAK_LAG_STEP_S = 2.0


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson's r; NaN for fewer than 3 pairs or a constant side (no correlation to speak of)."""
    if len(a) < 3 or np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def shifted(a: np.ndarray, b: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The pairs (a(t), b(t + k rows)) of two series sampled together, for k of either
    sign (|k| below their length)."""
    n = len(a)
    return (a[:n - k], b[k:]) if k >= 0 else (a[-k:], b[:n + k])


def lag_curve(a: np.ndarray, b: np.ndarray, interval_s: float,
              max_s: float = PEAK_LAG_MAX_S, step_s: float = PEAK_LAG_STEP_S
              ) -> tuple[np.ndarray, np.ndarray]:
    """(lags s, corr(a(t), b(t + lag)) at each) over |lag| <= max_s, for two series
    sampled together every `interval_s`; NaN where a lag leaves too few rows. A lag is
    the whole number of rows nearest each step of `step_s`, in seconds (rows coarser than
    the step give each row shift once).

    Rows missing either value are left out of every lag's correlation."""
    if not np.isfinite(interval_s) or interval_s <= 0:
        return np.zeros(0), np.zeros(0)
    shifts = np.unique(np.round(np.arange(-max_s, max_s + 1e-9, step_s) / interval_s))
    lags = shifts * interval_s
    corr = np.full(len(lags), np.nan)
    n = len(a)
    for i, k in enumerate(shifts.astype(int)):
        if abs(k) >= n - 3:
            continue
        x, y = shifted(a, b, k)
        ok = np.isfinite(x) & np.isfinite(y)
        corr[i] = correlation(x[ok], y[ok])
    return lags, corr


def peak_lag(a: np.ndarray, b: np.ndarray, interval_s: float,
             max_s: float = PEAK_LAG_MAX_S, step_s: float = PEAK_LAG_STEP_S
             ) -> tuple[float, float]:
    """(lag s, correlation) of lag_curve's largest correlation (the earliest of ties);
    NaN where no lag has one."""
    lags, corr = lag_curve(a, b, interval_s, max_s, step_s)
    if not len(corr) or not np.isfinite(corr).any():
        return float("nan"), float("nan")
    i = int(np.nanargmax(corr))
    return float(lags[i]), float(corr[i])
