"""What the network's input is made of, computed the same way by training
(host.learning.dataset), the held replay (host.runtime.held_replay) and the live
estimator (host.runtime.estimator, which keeps the running sums tick by tick).

- Rows held at a period: a recording or coordinator slower than the tick gives, at every
  tick, the latest row at or before it (`in_force`, `tick_rows`).
- Each link relative to its own running mean since the session started (`running_mean`).
- Columns the network must not read, entered as 0 (`zero_columns`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# Times within this of a row's time count as at it (float sums of ticks are not exact).
TIME_EPSILON_S = 1e-9


def in_force(row_t_s: np.ndarray, at_t_s: np.ndarray) -> np.ndarray:
    """Index of the latest row at or before each time (-1 before the first row)."""
    return np.searchsorted(row_t_s, np.asarray(at_t_s) + TIME_EPSILON_S, side="right") - 1


def tick_rows(t_s: np.ndarray, tick_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Times every tick_s from the first row on, and the index of the row in force at each."""
    t_s = np.asarray(t_s, dtype=np.float64)
    if len(t_s) == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    n = int(np.floor((t_s[-1] - t_s[0]) / tick_s + TIME_EPSILON_S)) + 1
    ticks = t_s[0] + np.arange(n) * tick_s
    return ticks, in_force(t_s, ticks).astype(np.int64)


def running_mean(values: np.ndarray) -> np.ndarray:
    """Each column's mean over its rows so far, from its first finite value on (causal:
    row i sees rows up to i only); NaN before a column's first value. NaN rows after
    that are skipped (the mean holds)."""
    x = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(x)
    total = np.cumsum(np.where(finite, x, 0.0), axis=0)
    count = np.cumsum(finite, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def zero_columns(values: np.ndarray, columns: Sequence[int]) -> np.ndarray:
    """A float32 copy with the given columns (last axis) 0 where they hold a value; NaN,
    a node not heard yet, stays NaN."""
    out = np.array(values, dtype=np.float32)
    cols = list(columns)
    out[..., cols] = np.where(np.isfinite(out[..., cols]), np.float32(0), np.nan)
    return out
