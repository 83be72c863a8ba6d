"""The training configuration: everything that determines a run (a run's config.json,
a recipe's "train" part), and the default recipe a lab gets.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from host.core.defaults import CONTEXT_WINDOW_TICKS, N_BINS, REFERENCE_SETTLE_S, WINDOW_TICKS
from host.core.errors import InputError
from host.estimation.model_input import ModelInput
from host.estimation.motion_prior import MOTION_PRIORS
from host.learning.dataset import DEFAULT_KERNEL
from host.learning.early_stopping import STOP_METRICS, StopRule
from host.learning.heading import USE_HEADING
from host.learning.models import MODELS
from host.learning.splits import PROTOCOLS

LR_SCHEDULES = ("constant", "cosine")
ADAPT_METHODS = ("retrain", "offset", "target-offset")
DEFAULT_RECIPE = "default"
# The default recipe's ctxridge contexts in seconds: the latest reading, then running
# means over 2.4, 12, 24 and 48 s (at 0.12 s ticks: 1, 20, 100, 200, 400 ticks).
DEFAULT_CONTEXTS_S = (0.12, 2.4, 12.0, 24.0, 48.0)
# ... and the fingerprint's: the longer running means only (single readings are noise
# to a nearest-neighbour distance)
FINGERPRINT_CONTEXTS_S = (12.0, 24.0, 48.0)
# Models whose input is not the paper's 20-tick window (see docs/evaluation.md).
MODEL_WINDOWS = dict.fromkeys(("ctxridge", "kernelfp", "blend"), CONTEXT_WINDOW_TICKS)


@dataclass
class TrainConfig:
    """Everything that determines a training run (saved as config.json)."""

    model: str = "lstm"
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    protocol: str = "blocked"  # "paper" is the leaky random split (docs/evaluation.md)
    iterations: int = 3000
    batch_size: int = 1024
    lr: float = 1e-4
    lr_schedule: str = "constant"  # or "cosine": lr decays to 0 over the iterations
    clip_norm: float = 10.0
    weight_decay: float = 0.0
    seed: int = 0
    window: int = WINDOW_TICKS  # ticks per window; build_parser picks the model's default
    kernel: int = DEFAULT_KERNEL
    n_bins: int = N_BINS
    n_folds: int = 5
    adapt_s: float = 0.0
    loso_groups: int = 0  # loso: 0 = one session per fold, G = sessions dealt into G folds
    refit: bool = False  # after the folds, train the checkpoint's model on every window
    eval_every: int = 100
    # Early stopping (host.learning.early_stopping): every check_every iterations the
    # loss on held_out_share of the fold's training windows is measured, the best
    # weights kept, and training stops after `patience` checks without a new best;
    # `iterations` is then a ceiling. patience 0: every iteration, the last weights
    # (the authors' fixed 3 000 under `paper`).
    patience: int = 5
    held_out_share: float = 0.1
    held_out_pieces: int = 1  # stretches per session the share is taken from (time order)
    check_every: int = 100
    # What the check measures (early_stopping.STOP_METRICS): the bin error, since the
    # calibration's temperature corrects over-confidence afterwards, which the held-out
    # cross-entropy would count against the weights (on the simulator the two stop
    # alike: docs/performance.md).
    stop_metric: str = "bin-error"
    threads: int = 2
    recipe: str = ""  # "default" for the recipe `default_config` builds (rows are named so)
    track: bool = False  # score the forward filter's estimate (host.estimation.tracker)
    interval: float = 0.8  # the stated central interval
    max_speed_mps: float = 0.0  # the box prior's speed (old files); 0 = from the training data
    diffusion_m2ps: float = 0.0  # the random walk's q (m²/s); 0 = from the training data
    # The tracker's motion prior (host.estimation.motion_prior.MOTION_PRIORS): the smeared
    # random walk of the training tracks' diffusion; the composing walk of the same diffusion,
    # loosened on held-out folds (measured, not the default: docs/evaluation.md says
    # why); or the older box of the training tracks' top speed.
    motion_prior: str = "random-walk"
    reference_settle_s: float = 0.0  # > 0: RSSI relative to the references' level (dataset)
    running_centre: bool = False  # every link relative to its own running mean (dataset)
    # Training session k is held at row interval hold_row_intervals_s[k % n] (0: as
    # recorded), so the network also learns what a window of held rows tells (dataset).
    hold_row_intervals_s: list[float] = field(default_factory=list)
    zero_references: bool = False  # reference columns enter the network as 0 (dataset)
    # loso adaptation: the adaptation windows join training ("retrain"), or the model,
    # trained without them, gets an output offset in metres ("offset") or an input
    # offset in dB on the target's column ("target-offset"), fitted on them
    adapt_method: str = "retrain"
    # The robot's heading (host.learning.heading): "auto" corrects the target's column
    # for the session's antenna pattern when every session has a camera heading, "on"
    # insists, "off" never; training sessions with their camera labels, held-out ones
    # label-free as the live estimator does. The model's metadata says which.
    use_heading: str = "auto"
    # With the heading used and `track`: a held-out session's filter also weighs the
    # path-loss law of its label-free corrected reading (host.estimation.path_loss), as
    # the live estimator does with a heading in force; False: the network's evidence alone.
    heading_law: bool = True

    @classmethod
    def from_dict(cls, values: object, source: Path | str | None = None) -> TrainConfig:
        """A configuration from JSON data (a run's config.json, a recipe's "train" part).

        Unknown keys and values of the wrong type are errors naming `source`, so a typo
        cannot fall back to a default silently. A missing "window" is the model's own
        default window, as on host.train's command line."""
        if not isinstance(values, dict):
            raise InputError("a training configuration must be a JSON object", source)
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise InputError(f"unknown training setting(s) {', '.join(unknown)} "
                             f"(have: {', '.join(known)})", source)
        defaults = cls()
        for key, value in values.items():
            want = type(getattr(defaults, key))
            ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
                  if want is float else
                  isinstance(value, want) and (want is bool or not isinstance(value, bool)))
            if not ok:
                raise InputError(f"training setting {key}={value!r} is not of type "
                                 f"{want.__name__}", source)
        values = {"window": MODEL_WINDOWS.get(values.get("model", defaults.model),
                                              WINDOW_TICKS), **values}
        typed: dict[str, Any] = {k: float(v) if type(getattr(defaults, k)) is float else v
                                 for k, v in values.items()}
        cfg = cls(**typed)
        cfg.validate(source)
        return cfg

    def validate(self, source: Path | str | None = None) -> None:
        """Names that must be known (model, protocol, learning-rate schedule, motion
        prior), counts that must be positive, and an input the runtime can honour."""
        for key, value, have in (("model", self.model, sorted(MODELS)),
                                 ("protocol", self.protocol, PROTOCOLS),
                                 ("lr_schedule", self.lr_schedule, LR_SCHEDULES),
                                 ("motion_prior", self.motion_prior, MOTION_PRIORS),
                                 ("stop_metric", self.stop_metric, STOP_METRICS),
                                 ("use_heading", self.use_heading, USE_HEADING)):
            if value not in have:
                raise InputError(f"unknown {key} {value!r} (have: {', '.join(have)})", source)
        for key in ("batch_size", "window", "n_bins", "n_folds", "eval_every", "threads",
                    "check_every", "held_out_pieces"):
            if getattr(self, key) < 1:
                raise InputError(f"training setting {key} must be at least 1", source)
        if self.iterations < 0 or self.lr <= 0:
            raise InputError("training settings need iterations >= 0 and lr > 0", source)
        if self.patience < 0 or not 0 <= self.held_out_share < 1:
            raise InputError("training settings need patience >= 0 and 0 <= "
                             "held_out_share < 1", source)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                   and v >= 0 for v in self.hold_row_intervals_s):
            raise InputError("training setting hold_row_intervals_s must be a list of "
                             "seconds >= 0", source)
        self.model_input.validate(source)

    @property
    def model_input(self) -> ModelInput:
        """How the network's input is made (stored in the model's metadata)."""
        return ModelInput(self.reference_settle_s, self.running_centre, self.zero_references)

    @property
    def name(self) -> str:
        return self.recipe or self.model

    @property
    def stop_rule(self) -> StopRule:
        return StopRule(self.patience, self.held_out_share, self.check_every,
                        self.stop_metric)


def default_config(tick_s: float, heading: bool = False, **overrides: Any) -> TrainConfig:
    """The recipe a lab gets by default: a blend of ContextRidge and kernel
    fingerprinting on running means in seconds (models.Blend; its weight, the filter's
    evidence temperature and the stated interval's width chosen on held-out folds by
    `calibrate`), every link relative to the references' level, the forward filter on
    top; under loso with adapt_s, the target's column shifted by the dB offset that best
    fits the adaptation windows.

    `heading`: the sessions' heading is in force (host.learning.preparation.uses_heading).
    Then every link is read relative to its own running mean instead of the references'
    level: once the pattern is taken out of the target, what is left between sessions is
    each one's own level, the board's mount and the room's, which the references' level
    does not carry (docs/evaluation.md, "The heading in training"). A `running_centre`
    override does the same: centring removes every link's own level, the references'
    included, so it takes the place of the references' level rather than joining it."""
    def ticks(seconds: tuple[float, ...]) -> list[int]:
        return sorted({max(1, int(round(c / tick_s))) for c in seconds})
    contexts = ticks(DEFAULT_CONTEXTS_S)
    base = dict(model="blend", model_kwargs={"ridge": {"contexts": contexts},
                                             "fingerprint": {"contexts": ticks(
                                                 FINGERPRINT_CONTEXTS_S)}},
                window=max(contexts), adapt_method="target-offset",
                recipe=DEFAULT_RECIPE, track=True, reference_settle_s=REFERENCE_SETTLE_S,
                iterations=0)
    if overrides.pop("running_centre", False) or heading:
        base.update(running_centre=True, reference_settle_s=0.0)
    return TrainConfig(**{**base, **overrides})
