"""Adapting a trained model to a new session from its first seconds (loso with adapt_s):
the target column's dB offset that best fits them, checked inside the training sessions
first; and the bin shift of an output offset in metres."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from host.learning.config import TrainConfig
from host.learning.dataset import DistanceBins, Normaliser, WindowSet
from host.learning.model_kind import DistanceNet
from host.learning.models import build_model, capabilities
from host.learning.prediction import predict_distance
from host.learning.splits import adaptation_part

# target-offset: the dB added to the target's column, searched over this grid
TARGET_OFFSET_GRID_DB = np.arange(-12.0, 12.5, 0.5)


def with_target_offset(x_dbm: np.ndarray, delta_db: float) -> np.ndarray:
    """Windows (M, W, N) with delta_db added to the target's column (column 0)."""
    shifted = x_dbm.copy()
    shifted[:, :, 0] += delta_db
    return shifted


def fit_target_offset(model: DistanceNet, normaliser: Normaliser, bins: DistanceBins,
                      adapt: WindowSet) -> float:
    """The dB on the target's column (TARGET_OFFSET_GRID_DB) whose arg-max predictions
    fit the adaptation windows best."""
    maes = []
    for delta in TARGET_OFFSET_GRID_DB:
        shifted = with_target_offset(adapt.x_dbm, delta)
        maes.append(np.mean(np.abs(predict_distance(model, normaliser.apply(shifted), bins)
                                   - adapt.y_m)))
    return float(TARGET_OFFSET_GRID_DB[int(np.argmin(maes))])


def target_offset_check(windows: WindowSet, train_idx: np.ndarray,
                        cfg: TrainConfig) -> dict[str, Any]:
    """Does the target offset fitted on a new session's first adapt_s seconds help? Asked
    of the training sessions alone (leave one training session out: the model fitted on
    the others, adapted on that session's first adapt_s seconds, scored on its purged
    rest, against the same model unadapted). The offset is used only where it lowered the
    summed MAE. With fewer than two training sessions, or a model that is not closed
    form (too costly to refit), nothing can tell, and the offset asked for is fitted."""
    sessions = [int(s) for s in np.unique(windows.session[train_idx])]
    closed = capabilities(cfg.model).closed_form
    if len(sessions) < 2 or not closed:
        return {"use": True, "why": "unchecked: " + ("fewer than two training sessions"
                                                      if closed else "not a closed-form model")}
    with_offset, without = [], []
    for s in sessions:
        inner = windows.subset(train_idx[windows.session[train_idx] != s])
        adapt, rest = adaptation_part(windows, s, cfg.adapt_s, windows.window)
        if not len(adapt) or not len(rest):
            continue
        normaliser = Normaliser.fit(inner.x_dbm)
        bins = DistanceBins.fit(inner.y_m, cfg.n_bins)
        model = build_model(cfg.model, window=windows.window, n_nodes=windows.x_dbm.shape[2],
                            n_bins=cfg.n_bins, **cfg.model_kwargs)
        model.fit_closed_form(torch.from_numpy(normaliser.apply(inner.x_dbm)), inner.y_m,
                              bins.centres, end_tick=inner.session * 10**9 + inner.end_tick)
        model.eval()
        held = np.array([s])  # the inner held-out session reads as a new one would
        delta = fit_target_offset(model, normaliser, bins, windows.subset(adapt, held))
        test = windows.subset(rest, held)
        shifted = with_target_offset(test.x_dbm, delta)
        with_offset.append(float(np.mean(np.abs(
            predict_distance(model, normaliser.apply(shifted), bins) - test.y_m))))
        without.append(float(np.mean(np.abs(
            predict_distance(model, normaliser.apply(test.x_dbm), bins) - test.y_m))))
    use = bool(with_offset) and sum(with_offset) < sum(without)
    return {"use": use, "inner_mae_cm_with_offset": [100 * v for v in with_offset],
            "inner_mae_cm_without": [100 * v for v in without]}


def shift_bins(probabilities: np.ndarray, shift_bins_: float) -> np.ndarray:
    """Distributions over bins moved by a whole number of bins (mass piles up at the ends)."""
    k = int(round(shift_bins_))
    if k == 0:
        return probabilities
    n = probabilities.shape[1]
    out = np.zeros_like(probabilities)
    np.add.at(out.T, np.clip(np.arange(n) + k, 0, n - 1), probabilities.T)  # bin i -> i + k
    return out
