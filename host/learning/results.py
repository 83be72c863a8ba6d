"""The records training returns: one fold's model and test predictions, and a
protocol's folds with the calibration shipped with the model."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host.learning.config import TrainConfig
from host.learning.dataset import DistanceBins, Normaliser, WindowSet
from host.learning.model_kind import DistanceNet
from host.learning.splits import Split


@dataclass
class FoldResult:
    split: Split
    model: DistanceNet
    normaliser: Normaliser
    bins: DistanceBins
    y_pred_m: np.ndarray  # predictions for split.test (the tracked ones when cfg.track)
    curve: list[dict[str, float]]  # test accuracy and E at evaluation points
    probabilities: np.ndarray | None = None  # (M, B) softmax on split.test
    lo_m: np.ndarray | None = None  # the stated interval on split.test (calibrate())
    hi_m: np.ndarray | None = None
    confidence: np.ndarray | None = None  # stated probability of the chosen bin
    temperature: float = 1.0  # the window distribution's (and the tracker's evidence's)
    output_spread_m: float = 0.0  # the tracked posterior's Gaussian blur
    walk_looseness: float = 1.0  # the composing walk's q over the measured one
    raw_pred_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # own arg-max
    offset_m: float = 0.0  # loso adaptation: metres added to the distance, or dB to the target
    # a mixture's components' (M, B) softmax on split.test (models.Blend), so that the
    # mixing weight can be chosen with the calibration; and the weight chosen
    components: list[np.ndarray] | None = None
    blend_weight: float | None = None
    # target-offset adaptation: whether the offset helped inside the training sessions
    adapt_check: dict[str, Any] = field(default_factory=dict)
    # early stopping: the iteration whose weights were kept, the last one run, and the
    # held-out loss at each check (host.learning.early_stopping)
    best_iteration: int | None = None
    stopped_iteration: int | None = None
    held_out_curve: list[tuple[int, float]] = field(default_factory=list)


@dataclass
class ProtocolResult:
    config: TrainConfig
    windows: WindowSet
    folds: list[FoldResult]
    refitted: FoldResult | None = None  # trained on every window (cfg.refit); no test part
    calibration: dict[str, Any] = field(default_factory=dict)  # for the shipped model
    timings: dict[str, float] = field(default_factory=dict)  # wall seconds per stage

    @property
    def final(self) -> FoldResult:
        """The model the checkpoint holds: the refit one, else the last fold's."""
        return self.refitted if self.refitted is not None else self.folds[-1]

    def pooled(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(test indices, predictions, fold of each) over all folds."""
        idx = np.concatenate([f.split.test for f in self.folds])
        pred = np.concatenate([f.y_pred_m for f in self.folds])
        fold = np.concatenate([np.full(len(f.split.test), k) for k, f in enumerate(self.folds)])
        return idx, pred, fold
