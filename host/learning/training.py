"""Training: the configuration, the loop over one fold, and a protocol's folds with their summary.

The run directory is `host.learning.checkpoint`'s; the command line is `host.train`'s.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from host.core.session import SessionError
from host.core.tracker import (
    TrackSettings,
    max_speed_from_track,
    posterior_summary,
    stated_summary,
)
from host.learning.calibration import (
    SPREAD_GRID,
    FoldEvidence,
    cross_fit,
    output_nll,
    softmax,
    temper,
    tracked,
    window_nll,
)
from host.learning.dataset import (
    DEFAULT_BINS,
    DEFAULT_KERNEL,
    DEFAULT_WINDOW,
    DistanceBins,
    Normaliser,
    SessionSeries,
    WindowSet,
    load_sessions,
    make_windows,
    prepare_session,
    relative_to_references,
)
from host.learning.metrics import WindowErrors, summarise_errors
from host.learning.models import build_model
from host.learning.splits import Split, make_splits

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
DEFAULT_SETTLE_S = 60.0
# Models whose input is not the paper's 20-tick window (see docs/evaluation.md).
MODEL_WINDOWS = {"ctxridge": 400, "kernelfp": 400, "blend": 400}
PREDICT_BATCH = 4096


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
    window: int = DEFAULT_WINDOW  # ticks per window; build_parser picks the model's default
    kernel: int = DEFAULT_KERNEL
    n_bins: int = DEFAULT_BINS
    n_folds: int = 5
    adapt_s: float = 0.0
    loso_groups: int = 0  # loso: 0 = one session per fold, G = sessions dealt into G folds
    refit: bool = False  # after the folds, train the checkpoint's model on every window
    eval_every: int = 100
    threads: int = 2
    recipe: str = ""  # "default" for the recipe `default_config` builds (rows are named so)
    track: bool = False  # score the forward filter's estimate (host.core.tracker)
    interval: float = 0.8  # the stated central interval
    max_speed_mps: float = 0.0  # tracker's motion prior; 0 = from the training data
    reference_settle_s: float = 0.0  # > 0: RSSI relative to the references' level (dataset)
    # loso adaptation: the adaptation windows join training ("retrain"), or the model,
    # trained without them, gets an output offset in metres ("offset") or an input
    # offset in dB on the target's column ("target-offset"), fitted on them
    adapt_method: str = "retrain"

    @property
    def name(self) -> str:
        return self.recipe or self.model


def default_config(tick_s: float, **overrides: Any) -> TrainConfig:
    """The recipe a lab gets by default: an even blend of ContextRidge and kernel
    fingerprinting on running means in seconds (models.Blend), every link relative to
    the references' level, the forward filter on top; under loso with adapt_s, the
    target's column shifted by the dB offset that best fits the adaptation windows."""
    def ticks(seconds: tuple[float, ...]) -> list[int]:
        return sorted({max(1, int(round(c / tick_s))) for c in seconds})
    contexts = ticks(DEFAULT_CONTEXTS_S)
    base = dict(model="blend", model_kwargs={"ridge": {"contexts": contexts},
                                             "fingerprint": {"contexts": ticks(
                                                 FINGERPRINT_CONTEXTS_S)}},
                window=max(contexts), adapt_method="target-offset",
                recipe=DEFAULT_RECIPE, track=True, reference_settle_s=DEFAULT_SETTLE_S,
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
    raw_pred_m: np.ndarray | None = None  # the model's own arg-max prediction
    offset_m: float = 0.0  # loso adaptation: metres added to the distance, or dB to the target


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


def _fit_gradient(model: torch.nn.Module, x_train: np.ndarray, labels: np.ndarray,
                  x_test: np.ndarray, y_test: np.ndarray, bins: DistanceBins,
                  cfg: TrainConfig, bar: tqdm | None) -> list[dict[str, float]]:
    """Adam on cross-entropy with global-norm clipping; shuffled epochs of batches."""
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
    for it in range(1, cfg.iterations + 1):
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
    return curve


def train_fold(windows: WindowSet, split: Split, cfg: TrainConfig,
               bar: tqdm | None = None) -> FoldResult:
    """Fit normalisation, bins and the model on split.train; predict split.test.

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
    if getattr(model, "closed_form", False):
        model.fit_closed_form(torch.from_numpy(x_train), train.y_m, bins.centres,
                              # one time axis over sessions, so inner folds never straddle two
                              end_tick=train.session * 10**9 + train.end_tick)
        curve = [_eval_point(model, x_test, test.y_m, bins, 0)] if len(test) else []
        if bar is not None:
            bar.update(cfg.iterations)
    else:
        curve = _fit_gradient(model, x_train, bins.label(train.y_m), x_test, test.y_m, bins,
                              cfg, bar)
    model.eval()
    offset = 0.0
    if offset_adapt and cfg.adapt_method == "target-offset":
        # The new session's target reads δ dB off (antenna, orientation, a re-seated
        # node): δ is the grid value whose predictions fit the adaptation windows best.
        adapt = windows.subset(split.adapt)
        maes = []
        for delta in TARGET_OFFSET_GRID_DB:
            shifted = adapt.x_dbm.copy()
            shifted[:, :, 0] += delta
            maes.append(np.mean(np.abs(predict_distance(model, normaliser.apply(shifted), bins)
                                       - adapt.y_m)))
        offset = float(TARGET_OFFSET_GRID_DB[int(np.argmin(maes))])
        shifted = test.x_dbm.copy()
        shifted[:, :, 0] += offset
        x_test = normaliser.apply(shifted)
        offset_adapt = False  # the offset is in the input, not the output
    probs = predict_probabilities(model, x_test) if len(test) else None
    pred = predict_distance(model, x_test, bins)
    if offset_adapt:
        adapt = windows.subset(split.adapt)
        offset = float(np.mean(adapt.y_m - predict_distance(model, normaliser.apply(adapt.x_dbm),
                                                            bins)))
        pred = pred + offset
        if probs is not None:
            probs = shift_bins(probs, offset / bins.width_m)
    return FoldResult(split, model, normaliser, bins, pred, curve, probabilities=probs,
                      raw_pred_m=pred, offset_m=offset)


def shift_bins(probabilities: np.ndarray, shift_bins_: float) -> np.ndarray:
    """Distributions over bins moved by a whole number of bins (mass piles up at the ends)."""
    k = int(round(shift_bins_))
    if k == 0:
        return probabilities
    n = probabilities.shape[1]
    out = np.zeros_like(probabilities)
    np.add.at(out.T, np.clip(np.arange(n) + k, 0, n - 1), probabilities.T)  # bin i -> i + k
    return out


def training_speed(windows: WindowSet, index: np.ndarray) -> float:
    """The tracker's speed limit from training windows: the fastest session's 99th
    percentile of |Δd|/Δt over about a second (host.core.tracker)."""
    speeds = []
    for s in np.unique(windows.session[index]):
        part = index[windows.session[index] == s]
        part = part[np.argsort(windows.t_s[part], kind="stable")]
        speeds.append(max_speed_from_track(windows.t_s[part], windows.y_m[part]))
    return max(speeds) if speeds else TrackSettings().max_speed_mps


def calibrate(result: ProtocolResult) -> None:
    """Fit temperatures on held-out folds (cross-fitted per fold) and fill each fold's
    stated interval and probability; with cfg.track the estimate becomes the tracked one
    (host.learning.calibration)."""
    cfg, ws = result.config, result.windows
    usable = [f for f in result.folds if f.probabilities is not None and len(f.split.test)]
    if not usable:
        return
    evidence = [FoldEvidence(f.probabilities, ws.y_m[f.split.test], ws.t_s[f.split.test],
                             ws.session[f.split.test], f.bins.edges) for f in usable]
    window_t, shipped_window_t = cross_fit([window_nll(e) for e in evidence])
    out_t, shipped_out_t = [0.0] * len(usable), 0.0
    if cfg.track:
        settings = [TrackSettings(max_speed_mps=cfg.max_speed_mps
                                  or training_speed(ws, f.split.train),
                                  temperature=t, interval=cfg.interval)
                    for f, t in zip(usable, window_t, strict=True)]
        posts = [tracked(e, st) for e, st in zip(evidence, settings, strict=True)]
        out_t, shipped_out_t = cross_fit([output_nll(p, e)
                                          for p, e in zip(posts, evidence, strict=True)],
                                         SPREAD_GRID)
    for k, (f, e) in enumerate(zip(usable, evidence, strict=True)):
        f.temperature = window_t[k]
        if cfg.track:
            out_t[k] *= f.bins.width_m  # bins -> metres
            s = stated_summary(posts[k], e.edges_m,
                               TrackSettings(output_spread_m=out_t[k], interval=cfg.interval))
            f.y_pred_m, f.confidence = s.distance_m, s.probability
        else:
            p = temper(e.probabilities, window_t[k])
            s = posterior_summary(p, e.edges_m, cfg.interval)
            f.confidence = p[np.arange(len(p)), f.bins.label(f.y_pred_m)]
        f.output_spread_m = out_t[k]
        f.lo_m, f.hi_m = s.lo_m, s.hi_m
    result.calibration = {
        "interval": cfg.interval,
        "temperature": shipped_window_t,
        "output_spread_m": shipped_out_t * result.final.bins.width_m,
        "max_speed_mps": cfg.max_speed_mps or training_speed(ws, result.final.split.train),
        "tracked": cfg.track,
        "fitted_on": f"held-out windows of {len(usable)} {cfg.protocol} fold(s), "
                     f"{sum(len(e.y_m) for e in evidence)} windows",
        "reference_settle_s": cfg.reference_settle_s,
    }


def run_protocol(windows: WindowSet, cfg: TrainConfig, progress: bool = True) -> ProtocolResult:
    splits = make_splits(windows, cfg.protocol, cfg.seed, cfg.n_folds, cfg.adapt_s,
                         cfg.loso_groups)
    fits = len(splits) + int(cfg.refit)
    with tqdm(total=cfg.iterations * fits, desc=f"{cfg.model}/{cfg.protocol}",
              unit="it", disable=not progress, file=sys.stderr) as bar:
        folds = [train_fold(windows, s, cfg, bar) for s in splits]
        refitted = None
        if cfg.refit:
            # The folds measured the recipe; the model shipped is the recipe on all data.
            everything = Split("refit", len(splits), np.arange(len(windows)),
                               np.zeros(0, dtype=np.int64),
                               f"refit on all {len(windows)} windows; metrics from the "
                               f"{len(splits)} {cfg.protocol} folds")
            refitted = train_fold(windows, everything, cfg, bar)
    result = ProtocolResult(cfg, windows, folds, refitted)
    calibrate(result)
    return result


def fold_errors(result: ProtocolResult, constant: bool = False) -> tuple[WindowErrors,
                                                                          np.ndarray]:
    """Per-window errors pooled over folds (each scored with its own fold's bins),
    in (session, time) order, and the session index of each. With `constant`, the
    errors of the constant prediction (each fold's training mean) on the same windows."""
    ws = result.windows
    parts, idx = [], []
    for f in result.folds:
        y_test = ws.y_m[f.split.test]
        if constant:
            pred = np.full(len(y_test), float(np.mean(ws.y_m[f.split.train])))
            parts.append(WindowErrors.of(y_test, pred, f.bins))
        else:
            parts.append(WindowErrors.of(y_test, f.y_pred_m, f.bins, f.lo_m, f.hi_m,
                                         f.confidence, result.config.interval))
        idx.append(f.split.test)
    errors, idx = WindowErrors.concat(parts), np.concatenate(idx)
    order = np.lexsort((ws.t_s[idx], ws.session[idx]))
    return errors.take(order), ws.session[idx[order]]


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


def load_windows(data: Path | str, window: int, kernel: int,
                 reference_settle_s: float = 0.0) -> tuple[list[SessionSeries], WindowSet]:
    series = [prepare_session(s, kernel) for s in load_sessions(data)]
    return series, make_windows(model_series(series, reference_settle_s), window)


def model_series(series: list[SessionSeries], reference_settle_s: float) -> list[SessionSeries]:
    """The series as the model sees them: relative to the references' level when asked."""
    if reference_settle_s <= 0:
        return series
    return [relative_to_references(s, reference_settle_s) for s in series]
