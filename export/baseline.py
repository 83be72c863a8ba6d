"""The constant-mean baseline, scored exactly as the run scored its model.

Every accuracy figure stands next to a constant prediction (the training mean
distance). The checkpoint's metrics have no baseline, so export recomputes it on
the run's own data, protocol, seed and folds (config.json) and stores both, plus
the value the constant predicts for the shipped network: the mean distance of the
data the checkpoint's network was trained on (the last fold's training part, or
every window for a run with --refit). host.infer scores that value live, beside
the network.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from host.core.errors import InputError
from host.learning.dataset import SessionSeries


@dataclass(frozen=True)
class ConstantScore:
    """The constant baseline's pooled metrics and the value it predicts for the shipped model."""

    metrics: dict[str, Any]  # host.learning.metrics Report as a dict, same folds as the run's
    prediction_m: float  # training mean of the last fold (the checkpoint's training data)


def constant_baseline(series: list[SessionSeries], config: dict[str, Any]) -> ConstantScore:
    """The constant mean scored under the run's protocol, seed and folds."""
    from host.learning.baselines import ConstantMean
    from host.learning.dataset import DistanceBins, make_windows
    from host.learning.metrics import WindowErrors, summarise_errors
    from host.learning.splits import make_splits

    try:
        window, seed = int(config.get("window", 20)), int(config.get("seed", 0))
        n_folds, loso_groups = int(config.get("n_folds", 5)), int(config.get("loso_groups", 0))
        adapt_s = float(config.get("adapt_s", 0.0))
    except (TypeError, ValueError) as exc:
        raise InputError(f"config.json holds a value of the wrong type ({exc})") from None
    windows = make_windows(series, window)
    splits = make_splits(windows, str(config["protocol"]), seed, n_folds=n_folds,
                         adapt_s=adapt_s, loso_groups=loso_groups)
    parts, tested = [], []
    constant = ConstantMean()
    for split in splits:
        train, test = windows.subset(split.train), windows.subset(split.test)
        constant = ConstantMean().fit(train.x_dbm, train.y_m)
        parts.append(WindowErrors.of(test.y_m, constant.predict(test.x_dbm),
                                     DistanceBins.fit(train.y_m)))
        tested.append(split.test)
    idx = np.concatenate(tested)
    # Time order within each session, as the run's own metrics (the bootstrap needs it).
    order = np.lexsort((windows.t_s[idx], windows.session[idx]))
    report = summarise_errors(WindowErrors.concat(parts).take(order), seed=seed).to_dict()
    if config.get("refit"):
        constant = ConstantMean().fit(windows.x_dbm, windows.y_m)
    return ConstantScore(metrics=report, prediction_m=constant.value_m)
