"""Each link relative to its own running mean: the running mean itself.

The shipped network reads every column minus the mean of that column's values since
the session started (host.learning.dataset.centred_on_running_mean), offline in the
held replay (host.runtime.held_replay) and live (host.runtime.estimator keeps the same
sums tick by tick). It lives in host.core because learning and runtime may not import
each other and must compute exactly the same thing.
"""

from __future__ import annotations

import numpy as np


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
