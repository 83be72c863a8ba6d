"""Scoring over folds, one way for everything: a trained model, the constant, any baseline.

A fold's predictions for its test windows are scored with the distance bins fitted
on that fold's training part, the folds' per-window errors are pooled and put in
(session, time) order (the block bootstrap needs time order), and the pooled errors
are summarised. `host.learning.protocol` scores its folds' models this way,
`host.learning.evaluation` its baselines, and export's constant baseline is either
the run's own stored figure or, for a run that has none, computed here too: so the
model and the constant are always scored by this one function over the same folds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from host.core.defaults import N_BINS
from host.learning.baselines import build_baseline
from host.learning.dataset import DistanceBins, WindowSet
from host.learning.metrics import WindowErrors, summarise_errors
from host.learning.splits import Split


@dataclass(frozen=True)
class FoldPrediction:
    """One fold's distance predictions for its test windows, with the fold's own bins."""

    split: Split
    y_pred_m: np.ndarray  # one per index of split.test
    bins: DistanceBins  # fitted on split.train
    lo_m: np.ndarray | None = None  # the stated interval per window, where there is one
    hi_m: np.ndarray | None = None
    confidence: np.ndarray | None = None  # the stated probability of the chosen bin
    interval: float | None = None  # the interval's stated coverage (0.8)


def pooled_errors(windows: WindowSet, folds: Sequence[FoldPrediction]
                  ) -> tuple[WindowErrors, np.ndarray]:
    """Per-window errors pooled over folds (each scored with its own fold's bins), in
    (session, time) order, and the session index of each window."""
    parts = [WindowErrors.of(windows.y_m[f.split.test], f.y_pred_m, f.bins, f.lo_m, f.hi_m,
                             f.confidence, f.interval) for f in folds]
    idx = np.concatenate([f.split.test for f in folds])
    order = np.lexsort((windows.t_s[idx], windows.session[idx]))
    return WindowErrors.concat(parts).take(order), windows.session[idx[order]]


def summarise_folds(windows: WindowSet, folds: Sequence[FoldPrediction],
                    seed: int = 0) -> dict[str, Any]:
    """The pooled folds' metrics (host.learning.metrics Report as a dict)."""
    errors, _ = pooled_errors(windows, folds)
    return summarise_errors(errors, seed=seed).to_dict()


def baseline_folds(windows: WindowSet, splits: Sequence[Split], name: str,
                   n_bins: int = N_BINS,
                   bins: Sequence[DistanceBins] | None = None) -> list[FoldPrediction]:
    """A baseline (host.learning.baselines, e.g. "constant") fitted on each split's
    training part and predicting its test part. `bins`: the folds' own bins when a
    model was already scored on these splits (the same bins; saves refitting them)."""
    out = []
    for k, split in enumerate(splits):
        y_train = windows.y_m[split.train]
        tested = split.tested_sessions(windows)
        model = build_baseline(name).fit(windows.subset(split.train, tested).x_dbm, y_train)
        fold_bins = bins[k] if bins is not None else DistanceBins.fit(y_train, n_bins)
        out.append(FoldPrediction(split, model.predict(windows.subset(split.test,
                                                                      tested).x_dbm),
                                  fold_bins))
    return out
