"""Training: the configuration, the loop over one fold, and a protocol's folds with their summary.

The run directory is `host.learning.checkpoint`'s; the command line is `host.train`'s.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from host.core.defaults import CONTEXT_WINDOW_TICKS, N_BINS, REFERENCE_SETTLE_S, WINDOW_TICKS
from host.core.errors import InputError
from host.core.session import SessionError
from host.estimation.tracker import (
    MOTION_PRIORS,
    TrackSettings,
    diffusion_from_track,
    max_speed_from_track,
    posterior_summary,
    stated_summary,
)
from host.learning.calibration import (
    FoldEvidence,
    choose_tracking,
    cross_fit,
    softmax,
    temper,
    window_nll,
)
from host.learning.dataset import (
    DEFAULT_KERNEL,
    DistanceBins,
    Normaliser,
    SessionSeries,
    WindowSet,
    centred_on_running_mean,
    held_at_row_interval,
    load_sessions,
    make_windows,
    prepare_session,
    relative_to_references,
    without_reference_moves,
)
from host.learning.metrics import WindowErrors, summarise_errors
from host.learning.models import MODELS, build_model
from host.learning.scoring import FoldPrediction, baseline_folds, pooled_errors
from host.learning.splits import PROTOCOLS, Split, adaptation_part, make_splits

LR_SCHEDULES = ("constant", "cosine")
ADAPT_METHODS = ("retrain", "offset", "target-offset")
# target-offset: the dB added to the target's column, searched over this grid
TARGET_OFFSET_GRID_DB = np.arange(-12.0, 12.5, 0.5)
DEFAULT_RECIPE = "default"
# The default recipe's ctxridge contexts in seconds: the latest reading, then running
# means over 2.4, 12, 24 and 48 s (at 0.12 s ticks: 1, 20, 100, 200, 400 ticks).
DEFAULT_CONTEXTS_S = (0.12, 2.4, 12.0, 24.0, 48.0)
# ... and the fingerprint's: the longer running means only (single readings are noise
# to a nearest-neighbour distance)
FINGERPRINT_CONTEXTS_S = (12.0, 24.0, 48.0)
# Models whose input is not the paper's 20-tick window (see docs/evaluation.md).
MODEL_WINDOWS = dict.fromkeys(("ctxridge", "kernelfp", "blend"), CONTEXT_WINDOW_TICKS)
PREDICT_BATCH = 4096
# A blend's ridge weight, chosen with the tracker's calibration on held-out folds
BLEND_WEIGHT_GRID = (0.0, 0.25, 0.5, 0.75, 1.0)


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
    threads: int = 2
    recipe: str = ""  # "default" for the recipe `default_config` builds (rows are named so)
    track: bool = False  # score the forward filter's estimate (host.estimation.tracker)
    interval: float = 0.8  # the stated central interval
    max_speed_mps: float = 0.0  # the box prior's speed (old files); 0 = from the training data
    diffusion_m2ps: float = 0.0  # the random walk's q (m²/s); 0 = from the training data
    # The tracker's motion prior (host.estimation.tracker.MOTION_PRIORS): the smeared random
    # walk of the training tracks' diffusion; the composing walk of the same diffusion,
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

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: Path | str | None = None) -> TrainConfig:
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
        cfg = cls(**{k: float(v) if type(getattr(defaults, k)) is float else v
                     for k, v in values.items()})
        cfg.validate(source)
        return cfg

    def validate(self, source: Path | str | None = None) -> None:
        """Names that must be known: model, protocol, learning-rate schedule."""
        for key, value, have in (("model", self.model, sorted(MODELS)),
                                 ("protocol", self.protocol, PROTOCOLS),
                                 ("lr_schedule", self.lr_schedule, LR_SCHEDULES),
                                 ("motion_prior", self.motion_prior, MOTION_PRIORS)):
            if value not in have:
                raise InputError(f"unknown {key} {value!r} (have: {', '.join(have)})", source)
        for key in ("batch_size", "window", "n_bins", "n_folds", "eval_every", "threads"):
            if getattr(self, key) < 1:
                raise InputError(f"training setting {key} must be at least 1", source)
        if self.iterations < 0 or self.lr <= 0:
            raise InputError("training settings need iterations >= 0 and lr > 0", source)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                   and v >= 0 for v in self.hold_row_intervals_s):
            raise InputError("training setting hold_row_intervals_s must be a list of "
                             "seconds >= 0", source)

    @property
    def name(self) -> str:
        return self.recipe or self.model


def default_config(tick_s: float, **overrides: Any) -> TrainConfig:
    """The recipe a lab gets by default: a blend of ContextRidge and kernel
    fingerprinting on running means in seconds (models.Blend; its weight, the filter's
    evidence temperature and the stated interval's width chosen on held-out folds by
    `calibrate`), every link relative to the references' level, the forward filter on
    top; under loso with adapt_s, the target's column shifted by the dB offset that best
    fits the adaptation windows."""
    def ticks(seconds: tuple[float, ...]) -> list[int]:
        return sorted({max(1, int(round(c / tick_s))) for c in seconds})
    contexts = ticks(DEFAULT_CONTEXTS_S)
    base = dict(model="blend", model_kwargs={"ridge": {"contexts": contexts},
                                             "fingerprint": {"contexts": ticks(
                                                 FINGERPRINT_CONTEXTS_S)}},
                window=max(contexts), adapt_method="target-offset",
                recipe=DEFAULT_RECIPE, track=True, reference_settle_s=REFERENCE_SETTLE_S,
                iterations=0)
    return TrainConfig(**{**base, **overrides})


@dataclass
class FoldResult:
    split: Split
    model: torch.nn.Module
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
    raw_pred_m: np.ndarray | None = None  # the model's own arg-max prediction
    offset_m: float = 0.0  # loso adaptation: metres added to the distance, or dB to the target
    # a mixture's components' (M, B) softmax on split.test (models.Blend), so that the
    # mixing weight can be chosen with the calibration; and the weight chosen
    components: list[np.ndarray] | None = None
    blend_weight: float | None = None
    # target-offset adaptation: whether the offset helped inside the training sessions
    adapt_check: dict[str, Any] = field(default_factory=dict)


@dataclass
class ProtocolResult:
    config: TrainConfig
    windows: WindowSet
    folds: list[FoldResult]
    refitted: FoldResult | None = None  # trained on every window (cfg.refit); no test part
    calibration: dict[str, Any] = field(default_factory=dict)  # for the shipped model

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


def set_determinism(seed: int, threads: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed)
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)


def predict_probabilities(model: torch.nn.Module, x_norm: np.ndarray) -> np.ndarray:
    """(M, B) softmax of the model's logits."""
    model.eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(x_norm), PREDICT_BATCH):
            out.append(softmax(model(torch.from_numpy(x_norm[i:i + PREDICT_BATCH])).numpy()))
    return np.concatenate(out) if out else np.zeros((0, 0))


def predict_distance(model: torch.nn.Module, x_norm: np.ndarray,
                     bins: DistanceBins) -> np.ndarray:
    """The centre of each window's arg-max bin, in metres."""
    model.eval()
    labels = []
    with torch.no_grad():
        for i in range(0, len(x_norm), PREDICT_BATCH):
            labels.append(model(torch.from_numpy(x_norm[i:i + PREDICT_BATCH])).argmax(1).numpy())
    return bins.centre(np.concatenate(labels)) if labels else np.zeros(0)


def _eval_point(model: torch.nn.Module, x_test: np.ndarray, y_test: np.ndarray,
                bins: DistanceBins, iteration: int) -> dict[str, float]:
    pred = predict_distance(model, x_test, bins)
    true_bin, pred_bin = bins.label(y_test), bins.label(pred)
    width_cm = bins.width_m * 100
    return {"iteration": iteration,
            "bin_accuracy": float(np.mean(true_bin == pred_bin)),
            "e_cm": float(np.mean(np.abs(true_bin - pred_bin) * width_cm + width_cm / 2)),
            "mae_cm": float(np.mean(np.abs(pred - y_test)) * 100)}


class TrainingInterrupted(Exception):  # noqa: N818 - it is how Ctrl-C arrives here
    """Ctrl-C during training. `folds` are the folds finished; `state` the fold in
    progress after its last whole iteration, enough to continue it exactly
    (`run_protocol(..., resume=...)` with `resume_state()`)."""

    def __init__(self, folds: list[FoldResult], state: dict[str, Any] | None) -> None:
        super().__init__("training interrupted")
        self.folds = folds
        self.state = state

    def resume_state(self) -> dict[str, Any]:
        """Plain tensors and values only (torch.load(weights_only=True) reads it back)."""
        return {"finished": [{"fold": f.split.fold, "model": f.model.state_dict(),
                              "curve": f.curve} for f in self.folds],
                "current": self.state}


class _DeferredInterrupt:
    """While active, a first Ctrl-C only sets `requested` (training stops after the
    iteration in hand, so the state saved is whole); a second one interrupts at once."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None

    def __enter__(self) -> _DeferredInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def _fit_gradient(model: torch.nn.Module, x_train: np.ndarray, labels: np.ndarray,
                  x_test: np.ndarray, y_test: np.ndarray, bins: DistanceBins,
                  cfg: TrainConfig, bar: tqdm | None,
                  resume: dict[str, Any] | None = None,
                  interrupt: _DeferredInterrupt | None = None) -> list[dict[str, float]]:
    """Adam on cross-entropy with global-norm clipping; shuffled epochs of batches.
    On Ctrl-C (through `interrupt`), raises TrainingInterrupted with the state after
    the last whole iteration; `resume` continues from such a state, bit for bit."""
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    # Cosine decay: the last iterations take small steps, so the weights kept do not
    # depend on where the last few noisy mini-batches happened to throw them.
    schedule = (torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.iterations)
                if cfg.lr_schedule == "cosine" else None)
    loss_fn = torch.nn.CrossEntropyLoss()
    gen = torch.Generator().manual_seed(cfg.seed)
    xt, yt = torch.from_numpy(x_train), torch.from_numpy(labels)
    batch = min(cfg.batch_size, len(xt))
    order, pos = torch.randperm(len(xt), generator=gen), 0
    curve: list[dict[str, float]] = []
    first = 1
    if resume is not None:
        model.load_state_dict(resume["model"])
        opt.load_state_dict(resume["optimizer"])
        if schedule is not None:
            schedule.load_state_dict(resume["schedule"])
        gen.set_state(resume["generator"])
        torch.set_rng_state(resume["torch_rng"])
        order, pos = resume["order"], int(resume["pos"])
        curve = list(resume["curve"])
        first = int(resume["iteration"]) + 1
        if bar is not None:
            bar.update(first - 1)
    for it in range(first, cfg.iterations + 1):
        if pos + batch > len(order):
            order, pos = torch.randperm(len(xt), generator=gen), 0
        idx = order[pos:pos + batch]
        pos += batch
        model.train()
        opt.zero_grad()
        loss = loss_fn(model(xt[idx]), yt[idx])
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip_norm)
        opt.step()
        if schedule is not None:
            schedule.step()
        if bar is not None:
            bar.update(1)
            if it % 50 == 0:
                bar.set_postfix(loss=f"{loss.item():.3f}")
        if len(x_test) and (it % cfg.eval_every == 0 or it == cfg.iterations):
            curve.append(_eval_point(model, x_test, y_test, bins, it))
        if interrupt is not None and interrupt.requested and it < cfg.iterations:
            raise TrainingInterrupted([], {
                "iteration": it, "model": model.state_dict(), "optimizer": opt.state_dict(),
                "schedule": schedule.state_dict() if schedule is not None else {},
                "generator": gen.get_state(), "torch_rng": torch.get_rng_state(),
                "order": order, "pos": pos, "curve": curve})
    return curve


def train_fold(windows: WindowSet, split: Split, cfg: TrainConfig,
               bar: tqdm | None = None, resume: dict[str, Any] | None = None,
               interrupt: _DeferredInterrupt | None = None,
               trained: dict[str, Any] | None = None) -> FoldResult:
    """Fit normalisation, bins and the model on split.train; predict split.test.
    `trained` (a finished fold's saved weights and curve) skips the fitting.

    With cfg.adapt_method "offset", the held-out session's adaptation windows do not
    join training: the model's mean error on them is added to its test predictions."""
    offset_adapt = cfg.adapt_method in ("offset", "target-offset") and len(split.adapt) > 0
    train_idx = np.setdiff1d(split.train, split.adapt) if offset_adapt else split.train
    train, test = windows.subset(train_idx), windows.subset(split.test)
    if len(train) == 0:
        raise SessionError(f"{split.protocol} fold {split.fold}: no training windows")
    normaliser = Normaliser.fit(train.x_dbm)
    bins = DistanceBins.fit(train.y_m, cfg.n_bins)
    x_train, x_test = normaliser.apply(train.x_dbm), normaliser.apply(test.x_dbm)
    torch.manual_seed(cfg.seed + split.fold)
    model = build_model(cfg.model, window=windows.window, n_nodes=windows.x_dbm.shape[2],
                        n_bins=cfg.n_bins, **cfg.model_kwargs)
    if trained is not None:
        model.load_state_dict(trained["model"])
        curve = list(trained["curve"])
        if bar is not None:
            bar.update(cfg.iterations)
    elif getattr(model, "closed_form", False):
        model.fit_closed_form(torch.from_numpy(x_train), train.y_m, bins.centres,
                              # one time axis over sessions, so inner folds never straddle two
                              end_tick=train.session * 10**9 + train.end_tick)
        curve = [_eval_point(model, x_test, test.y_m, bins, 0)] if len(test) else []
        if bar is not None:
            bar.update(cfg.iterations)
    else:
        curve = _fit_gradient(model, x_train, bins.label(train.y_m), x_test, test.y_m, bins,
                              cfg, bar, resume, interrupt)
    model.eval()
    offset = 0.0
    adapt_check: dict[str, Any] = {}
    if offset_adapt and cfg.adapt_method == "target-offset":
        # The new session's target reads δ dB off (antenna, orientation, a re-seated
        # node): δ is the grid value whose predictions fit the adaptation windows best,
        # used only where the same adaptation helped inside the training sessions.
        adapt_check = target_offset_check(windows, train_idx, cfg)
        if adapt_check["use"]:
            offset = fit_target_offset(model, normaliser, bins, windows.subset(split.adapt))
        x_test = normaliser.apply(with_target_offset(test.x_dbm, offset))
        offset_adapt = False  # the offset is in the input, not the output
    probs = predict_probabilities(model, x_test) if len(test) else None
    parts = ([predict_probabilities(m, x_test) for m in model.components()]
             if hasattr(model, "components") and len(test) else None)
    pred = predict_distance(model, x_test, bins)
    if offset_adapt:
        adapt = windows.subset(split.adapt)
        offset = float(np.mean(adapt.y_m - predict_distance(model, normaliser.apply(adapt.x_dbm),
                                                            bins)))
        pred = pred + offset
        if probs is not None:
            probs = shift_bins(probs, offset / bins.width_m)
        if parts is not None:
            parts = [shift_bins(p, offset / bins.width_m) for p in parts]
    return FoldResult(split, model, normaliser, bins, pred, curve, probabilities=probs,
                      raw_pred_m=pred, offset_m=offset, components=parts,
                      adapt_check=adapt_check)


def with_target_offset(x_dbm: np.ndarray, delta_db: float) -> np.ndarray:
    """Windows (M, W, N) with delta_db added to the target's column (column 0)."""
    shifted = x_dbm.copy()
    shifted[:, :, 0] += delta_db
    return shifted


def fit_target_offset(model: torch.nn.Module, normaliser: Normaliser, bins: DistanceBins,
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
    closed = getattr(MODELS[cfg.model], "closed_form", False)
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
        delta = fit_target_offset(model, normaliser, bins, windows.subset(adapt))
        test = windows.subset(rest)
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


def _per_session(windows: WindowSet, index: np.ndarray,
                 measure: Callable[[np.ndarray, np.ndarray], float]) -> list[float]:
    out = []
    for s in np.unique(windows.session[index]):
        part = index[windows.session[index] == s]
        part = part[np.argsort(windows.t_s[part], kind="stable")]
        out.append(measure(windows.t_s[part], windows.y_m[part]))
    return out


def training_speed(windows: WindowSet, index: np.ndarray) -> float:
    """The box prior's speed limit from training windows: the fastest session's 99th
    percentile of |Δd|/Δt over about a second (host.estimation.tracker)."""
    return max(_per_session(windows, index, max_speed_from_track),
               default=TrackSettings().max_speed_mps)


def training_diffusion(windows: WindowSet, index: np.ndarray) -> float:
    """The random-walk prior from training windows: the median over sessions of each
    one's mean squared displacement over ten seconds per second (host.estimation.tracker);
    the median, so one session's camera glitches do not set it."""
    q = [v for v in _per_session(windows, index, diffusion_from_track) if v > 0]
    return float(np.median(q)) if q else 0.0


def track_motion(cfg: TrainConfig, windows: WindowSet, index: np.ndarray) -> TrackSettings:
    """The motion prior a model trained on windows[index] carries (before calibration
    loosens a composing walk): the configuration's values, or the training data's where
    they are 0; the box alone for motion_prior "box"."""
    speed = cfg.max_speed_mps or training_speed(windows, index)
    if cfg.motion_prior == "box":
        return TrackSettings(max_speed_mps=speed, interval=cfg.interval)
    diffusion = cfg.diffusion_m2ps or training_diffusion(windows, index)
    if cfg.motion_prior == "composing-walk":
        return TrackSettings(max_speed_mps=speed, walk_m2ps=diffusion, interval=cfg.interval)
    return TrackSettings(max_speed_mps=speed, diffusion_m2ps=diffusion, interval=cfg.interval)


def _motion_metadata(motion: TrackSettings, looseness: float) -> dict[str, float]:
    """The tracking metadata of a motion prior whose walk (if any) is `looseness` times
    the measured one: the walk the filter runs, and what it was made of."""
    out = {"max_speed_mps": motion.max_speed_mps}
    if motion.diffusion_m2ps > 0:
        out["diffusion_m2ps"] = motion.diffusion_m2ps
    if motion.walk_m2ps > 0:
        out["walk_m2ps"] = motion.walk_m2ps * looseness
        out["walk_measured_m2ps"] = motion.walk_m2ps
        out["walk_looseness"] = looseness
        out["walk_jump_rate_ps"] = motion.jump_rate_ps
    return out


def calibrate(result: ProtocolResult) -> None:
    """Fit the calibration on held-out folds (cross-fitted per fold) and fill each fold's
    stated interval and probability. Untracked: a window temperature. With cfg.track the
    estimate becomes the tracked one, and the evidence temperature, the output blur, for
    a composing walk its looseness and, for a blend, its mixing weight are chosen
    together on the filter's held-out output
    (host.learning.calibration.choose_tracking)."""
    cfg, ws = result.config, result.windows
    usable = [f for f in result.folds if f.probabilities is not None and len(f.split.test)]
    if not usable:
        return
    evidence = [FoldEvidence(f.probabilities, ws.y_m[f.split.test], ws.t_s[f.split.test],
                             ws.session[f.split.test], f.bins.edges) for f in usable]
    window_t, shipped_t = cross_fit([window_nll(e) for e in evidence])
    shipped_out, shipped_weight, shipped_loose = 0.0, None, 1.0
    if cfg.track:
        blended = all(f.components is not None for f in usable)
        weights = BLEND_WEIGHT_GRID if blended else (None,)
        options = [[e if w is None else replace(e, probabilities=MODELS["blend"].mix(
            *f.components, w)) for w in weights] for f, e in zip(usable, evidence, strict=True)]
        motions = [track_motion(cfg, ws, f.split.train) for f in usable]
        choices, shipped, posts = choose_tracking(options, motions, cfg.interval)
        shipped_t, shipped_out = shipped.temperature, shipped.spread_bins
        shipped_weight, shipped_loose = weights[shipped.weight], shipped.looseness
    for k, (f, e) in enumerate(zip(usable, evidence, strict=True)):
        if cfg.track:
            ch = choices[k]
            f.temperature, f.blend_weight = ch.temperature, weights[ch.weight]
            f.walk_looseness = ch.looseness
            f.probabilities = options[k][ch.weight].probabilities
            if f.blend_weight is not None:
                f.model.set_ridge_weight(f.blend_weight)
                if cfg.adapt_method != "offset" or not len(f.split.adapt):
                    # the unfiltered arg-max of the same mixture (metrics_untracked)
                    f.raw_pred_m = f.bins.centre(f.probabilities.argmax(axis=1))
            f.output_spread_m = ch.spread_bins * f.bins.width_m
            s = stated_summary(posts[k], e.edges_m,
                               TrackSettings(output_spread_m=f.output_spread_m,
                                             interval=cfg.interval))
            f.y_pred_m, f.confidence = s.distance_m, s.probability
        else:
            f.temperature = window_t[k]
            p = temper(e.probabilities, window_t[k])
            s = posterior_summary(p, e.edges_m, cfg.interval)
            f.confidence = p[np.arange(len(p)), f.bins.label(f.y_pred_m)]
        f.lo_m, f.hi_m = s.lo_m, s.hi_m
    if shipped_weight is not None and hasattr(result.final.model, "set_ridge_weight"):
        result.final.model.set_ridge_weight(shipped_weight)
    result.calibration = {
        "interval": cfg.interval,
        "temperature": shipped_t,  # the filter's evidence T when tracked
        "output_spread_m": shipped_out * result.final.bins.width_m,
        **_motion_metadata(track_motion(cfg, ws, result.final.split.train), shipped_loose),
        "tracked": cfg.track,
        "fitted_on": f"held-out windows of {len(usable)} {cfg.protocol} fold(s), "
                     f"{sum(len(e.y_m) for e in evidence)} windows",
        "reference_settle_s": cfg.reference_settle_s,
        "running_centre": cfg.running_centre,
        "zero_references": cfg.zero_references,
    }
    if shipped_weight is not None:
        result.calibration["blend_ridge_weight"] = shipped_weight


def run_protocol(windows: WindowSet, cfg: TrainConfig, progress: bool = True,
                 resume: dict[str, Any] | None = None,
                 catch_interrupt: bool = False) -> ProtocolResult:
    """Every fold of the protocol (and the refit). With `catch_interrupt`, Ctrl-C ends
    the fold in hand after its current iteration and raises TrainingInterrupted;
    `resume` (its `resume_state()`) continues such a run where it stopped."""
    splits = make_splits(windows, cfg.protocol, cfg.seed, cfg.n_folds, cfg.adapt_s,
                         cfg.loso_groups)
    everything = Split("refit", len(splits), np.arange(len(windows)),
                       np.zeros(0, dtype=np.int64),
                       f"refit on all {len(windows)} windows; metrics from the "
                       f"{len(splits)} {cfg.protocol} folds")
    # The folds measured the recipe; the model shipped is the recipe on all data.
    todo = splits + ([everything] if cfg.refit else [])
    finished = {f["fold"]: f for f in (resume or {}).get("finished", [])}
    current = (resume or {}).get("current")
    done: list[FoldResult] = []
    with tqdm(total=cfg.iterations * len(todo), desc=f"{cfg.model}/{cfg.protocol}",
              unit="it", disable=not progress, file=sys.stderr) as bar, \
            (_DeferredInterrupt() if catch_interrupt else contextlib.nullcontext()) as stop:
        for split in todo:
            state = current if split.fold == len(done) and split.fold not in finished else None
            try:
                done.append(train_fold(windows, split, cfg, bar, resume=state,
                                       interrupt=stop, trained=finished.get(split.fold)))
            except TrainingInterrupted as exc:
                raise TrainingInterrupted(done, exc.state) from None
            if stop is not None and stop.requested and split is not todo[-1]:
                raise TrainingInterrupted(done, None)  # between folds: nothing in progress
    folds = done[:len(splits)]
    refitted = done[len(splits)] if cfg.refit else None
    result = ProtocolResult(cfg, windows, folds, refitted)
    calibrate(result)
    return result


def fold_predictions(result: ProtocolResult, constant: bool = False) -> list[FoldPrediction]:
    """Each fold's test predictions with its bins: the trained models', or with `constant`
    the constant prediction's (each fold's training mean) on the same windows and bins."""
    if constant:
        return baseline_folds(result.windows, [f.split for f in result.folds], "constant",
                              bins=[f.bins for f in result.folds])
    return [FoldPrediction(f.split, f.y_pred_m, f.bins, f.lo_m, f.hi_m, f.confidence,
                           result.config.interval) for f in result.folds]


def fold_errors(result: ProtocolResult, constant: bool = False) -> tuple[WindowErrors,
                                                                          np.ndarray]:
    """Per-window errors pooled over folds (host.learning.scoring.pooled_errors), in
    (session, time) order, and the session index of each; with `constant`, the constant
    prediction's on the same windows."""
    return pooled_errors(result.windows, fold_predictions(result, constant))


def summarise(result: ProtocolResult, seed: int = 0) -> dict[str, Any]:
    """Metrics over all folds' test predictions, overall and per session, plus curves,
    each beside the constant prediction's on the same windows."""
    errors, session = fold_errors(result)
    constant, _ = fold_errors(result, constant=True)
    names = result.windows.names
    return {
        "protocol": result.config.protocol,
        "model": result.config.name,
        "calibration": result.calibration,
        "overall": summarise_errors(errors, seed=seed).to_dict(),
        "constant": summarise_errors(constant, seed=seed).to_dict(),
        "sessions": {names[s]: summarise_errors(errors.take(session == s), seed=seed).to_dict()
                     for s in np.unique(session)},
        "sessions_constant": {
            names[s]: summarise_errors(constant.take(session == s), seed=seed).to_dict()
            for s in np.unique(session)},
        "folds": [{"fold": f.split.fold, "description": f.split.description,
                   "n_train": len(f.split.train), "n_test": len(f.split.test),
                   "selected": getattr(f.model, "selected", None),
                   "temperature": f.temperature, "output_spread_m": f.output_spread_m,
                   "walk_looseness": f.walk_looseness,
                   "blend_ridge_weight": f.blend_weight,
                   "target_offset_check": f.adapt_check or None,
                   "offset_m": f.offset_m,
                   **train_sessions(result.windows, f.split),
                   "curve": f.curve} for f in result.folds],
    }


def session_ticks(windows: WindowSet) -> dict[int, float]:
    """Median window-to-window time of each session (its row interval)."""
    out = {}
    for s in np.unique(windows.session):
        t = np.sort(windows.t_s[windows.session == s])
        out[int(s)] = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    return out


def train_sessions(windows: WindowSet, split: Split) -> dict[str, Any]:
    """Which sessions a fold trained on (adaptation windows aside), how many, and
    whether their row intervals differ from the test sessions' (a mixed-tick fold)."""
    ticks = session_ticks(windows)
    trained = sorted(set(np.unique(windows.session[np.setdiff1d(split.train, split.adapt)])))
    tested = sorted(set(np.unique(windows.session[split.test])))
    intervals = {round(ticks[s], 2) for s in trained + tested}  # to the nearest 10 ms
    return {"train_sessions": [windows.names[s] for s in trained],
            "n_train_sessions": len(trained), "mixed_ticks": len(intervals) > 1}


def load_windows(data: Path | str, cfg: TrainConfig) -> tuple[list[SessionSeries], WindowSet]:
    series = [prepare_session(s, cfg.kernel) for s in load_sessions(data)]
    return series, make_windows(model_series(series, cfg), cfg.window)


def model_series(series: list[SessionSeries], cfg: TrainConfig) -> list[SessionSeries]:
    """The series as the model sees them: held at their row intervals (session k at the
    k-th interval, cyclically), then relative to each link's own running mean or to the
    references' level, then without the references' moves, each when cfg asks."""
    intervals = cfg.hold_row_intervals_s
    if intervals:
        series = [held_at_row_interval(s, float(intervals[k % len(intervals)]))
                  for k, s in enumerate(series)]
    if cfg.running_centre:
        series = [centred_on_running_mean(s) for s in series]
    elif cfg.reference_settle_s > 0:
        series = [relative_to_references(s, cfg.reference_settle_s) for s in series]
    if cfg.zero_references:
        series = [without_reference_moves(s) for s in series]
    return series
