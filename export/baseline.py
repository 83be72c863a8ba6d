"""The constant-mean baseline beside the exported model, scored as the run scored its model.

Every accuracy figure stands next to a constant prediction (the training mean
distance). `host.train` stores the constant's metrics, pooled over the same folds by
the same function as the model's (host.learning.scoring), in the run's metrics.json
("constant"); export copies them into the model. Only for a run without them (one
trained before they were stored) are they computed here, by that same function, on
the run's data with its config.json. Either way export also works out the value the
constant predicts for the shipped network: the mean distance of the data the
checkpoint's network was trained on (the last fold's training part, or every window
for a run with refit). host.infer scores that value live, beside the network.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from host.learning.baselines import ConstantMean
from host.learning.checkpoint import METRICS_FILE
from host.learning.config import TrainConfig
from host.learning.dataset import SessionSeries, make_windows
from host.learning.scoring import baseline_folds, summarise_folds
from host.learning.splits import make_splits


@dataclass(frozen=True)
class ConstantScore:
    """The constant baseline's pooled metrics and the value it predicts for the shipped model."""

    metrics: dict[str, Any]  # host.learning.metrics Report as a dict, same folds as the run's
    prediction_m: float  # training mean of the checkpoint's training data
    stored: bool  # metrics taken from the run's metrics.json (else computed here)


def stored_constant(run_dir: Path) -> dict[str, Any] | None:
    """The constant's pooled metrics that training stored in the run, if it did."""
    path = run_dir / METRICS_FILE
    if not path.is_file():
        return None
    try:
        metrics = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    constant = metrics.get("constant") if isinstance(metrics, dict) else None
    return constant if isinstance(constant, dict) else None


def constant_baseline(series: list[SessionSeries], config: dict[str, Any],
                      stored: dict[str, Any] | None = None,
                      source: Path | str | None = None) -> ConstantScore:
    """The constant mean under the run's protocol, seed and folds (`config`: its
    config.json). `stored`: the run's own constant metrics, used as they are."""
    cfg = TrainConfig.from_dict(config, source)
    windows = make_windows(series, cfg.window)
    splits = make_splits(windows, cfg.protocol, cfg.seed, cfg.n_folds, cfg.adapt_s,
                         cfg.loso_groups)
    metrics = stored
    if metrics is None:
        metrics = summarise_folds(windows, baseline_folds(windows, splits, "constant",
                                                          cfg.n_bins), cfg.seed)
    trained_on = windows.y_m if cfg.refit else windows.y_m[splits[-1].train]
    prediction = ConstantMean().fit(windows.x_dbm[:0], trained_on).value_m
    return ConstantScore(metrics=metrics, prediction_m=prediction, stored=stored is not None)
