"""How a warming-up window's estimate is weakened and widened in the live estimator.

At the start of a run, before its window is full, the live estimator
(host.runtime.estimator) estimates from a window whose newest rows hold every node
(`rows_held` counts them), the older rows filled with each column's mean. Such a
window's evidence counts for sqrt(rows held / W) of a full one's (`warm_up_weight`) and
its interval grows by WARM_UP_WIDEN_M * (1 - rows held / W)^2 a side
(`warm_up_interval`): a heuristic, the calibration having been fitted on full windows
only (host.bench warmup measures its coverage). Apart from the estimator so that the
arithmetic can be measured and tested on its own.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from host.core.defaults import WARM_UP_WIDEN_M


def warm_up_weight(held: np.ndarray, window: int) -> np.ndarray:
    """The share of a full window's evidence that a window holding `held` of its
    `window` rows carries (1 when full): the filter divides its temperature by it."""
    return np.sqrt(np.minimum(held, window) / window)


def warm_up_interval(lo: np.ndarray, hi: np.ndarray, held: np.ndarray, window: int,
                     edges: Sequence[float], widen_m: float = WARM_UP_WIDEN_M
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The filter's interval [lo, hi] of windows holding `held` of their `window` rows,
    grown on each side by widen_m * (1 - held / window)^2 (a full window's unchanged),
    within the model's range: a window filled from its first seconds misleads the
    model more than its weakened evidence alone says."""
    missing = 1.0 - np.minimum(held, window) / window
    grow = widen_m * missing ** 2
    return (np.maximum(lo - grow, edges[0]).astype(lo.dtype),
            np.minimum(hi + grow, edges[-1]).astype(hi.dtype))


def rows_held(x: np.ndarray) -> np.ndarray:
    """(K,) for (K, W, N) windows: how many of the newest rows hold every column."""
    gap = ~np.isfinite(x).all(axis=2)  # (K, W) a row missing some column
    w = x.shape[1]
    last_gap = np.where(gap.any(axis=1), w - 1 - np.argmax(gap[:, ::-1], axis=1), -1)
    return (w - 1 - last_gap).astype(np.int64)
