"""A protocol's folds trained one after another (and the refit on every window), then
calibrated; their pooled errors and the run's summary beside the constant's."""

from __future__ import annotations

import contextlib
import time
from typing import Any

import numpy as np

from host.learning.config import TrainConfig
from host.learning.dataset import WindowSet
from host.learning.fold_calibration import calibrate
from host.learning.forked import forked_map
from host.learning.metrics import WindowErrors, summarise_errors
from host.learning.models import MODELS
from host.learning.pace import run_pace
from host.learning.progress import FoldBars
from host.learning.results import FoldResult, ProtocolResult
from host.learning.scoring import FoldPrediction, baseline_folds, pooled_errors
from host.learning.splits import Split, make_splits
from host.learning.training import DeferredInterrupt, TrainingInterrupted, train_fold


def run_protocol(windows: WindowSet, cfg: TrainConfig, progress: bool = True,
                 resume: dict[str, Any] | None = None,
                 catch_interrupt: bool = False, jobs: int = 1) -> ProtocolResult:
    """Every fold of the protocol (and the refit). With `catch_interrupt`, Ctrl-C ends
    the fold in hand after its current iteration and raises TrainingInterrupted;
    `resume` (its `resume_state()`) continues such a run where it stopped. `jobs` > 1
    fits a gradient model's folds, and runs the calibration's filters over them, that
    many at a time in worker processes, with the same results (host.learning.forked;
    the fits not with `catch_interrupt` or `resume`, whose state is one fold here)."""
    splits = make_splits(windows, cfg.protocol, cfg.seed, cfg.n_folds, cfg.adapt_s,
                         cfg.loso_groups)
    everything = Split("refit", len(splits), np.arange(len(windows)),
                       np.zeros(0, dtype=np.int64),
                       f"refit on all {len(windows)} windows; metrics from the "
                       f"{len(splits)} {cfg.protocol} folds")
    # The folds measured the recipe; the model shipped is the recipe on all data.
    todo = splits + ([everything] if cfg.refit else [])
    started = time.monotonic()
    gradient = not MODELS[cfg.model].capabilities.closed_form and cfg.iterations > 0
    bars = FoldBars(cfg.name, cfg.protocol, len(splits), cfg.refit, cfg.iterations, progress)
    workers = jobs > 1 and gradient and len(todo) > 1 and not catch_interrupt and resume is None
    if progress and gradient and len((resume or {}).get("finished", [])) < len(todo):
        bars.estimate(run_pace(windows, cfg), cfg.stop_rule.active, jobs if workers else 1)
    with contextlib.closing(bars):
        if workers:  # the largest training set first: the refit does not start last
            done = forked_map(lambda split: train_fold(windows, split, cfg), todo, jobs,
                              order=sorted(range(len(todo)), key=lambda i: -len(todo[i].train)),
                              each=lambda i, fold: bars.ended(todo[i].fold, fold))
        else:
            done = _fit_here(windows, todo, cfg, bars, gradient, resume, catch_interrupt)
    folds = done[:len(splits)]
    refitted = done[len(splits)] if cfg.refit else None
    result = ProtocolResult(cfg, windows, folds, refitted)
    trained = time.monotonic()
    calibrate(result, jobs)
    result.timings = {"fit_s": trained - started, "calibrate_s": time.monotonic() - trained}
    return result


def _fit_here(windows: WindowSet, todo: list[Split], cfg: TrainConfig, bars: FoldBars,
              gradient: bool, resume: dict[str, Any] | None,
              catch_interrupt: bool) -> list[FoldResult]:
    """The folds one after another in this process, with run_protocol's Ctrl-C and
    resume."""
    finished = {f["fold"]: f for f in (resume or {}).get("finished", [])}
    current = (resume or {}).get("current")
    done: list[FoldResult] = []
    with (DeferredInterrupt() if catch_interrupt else contextlib.nullcontext()) as stop:
        for split in todo:
            state = current if split.fold == len(done) and split.fold not in finished else None
            bar = bars.start(split.fold, gradient)
            try:
                done.append(train_fold(windows, split, cfg, bar, resume=state,
                                       interrupt=stop, trained=finished.get(split.fold)))
            except TrainingInterrupted as exc:
                raise TrainingInterrupted(done, exc.state) from None
            bars.finish(split.fold, done[-1])
            if stop is not None and stop.requested and split is not todo[-1]:
                raise TrainingInterrupted(done, None)  # between folds: nothing in progress
    return done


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


def summarise(result: ProtocolResult, seed: int = 0, jobs: int = 1) -> dict[str, Any]:
    """Metrics over all folds' test predictions, overall and per session, plus curves,
    each beside the constant prediction's on the same windows; the block bootstraps
    `jobs` at a time (host.learning.forked, the same numbers)."""
    errors, session = fold_errors(result)
    constant, _ = fold_errors(result, constant=True)
    names = result.windows.names
    ids = np.unique(session)
    parts = [errors, constant] + [e.take(session == s) for e in (errors, constant)
                                  for s in ids]
    reports = forked_map(lambda e: summarise_errors(e, seed=seed).to_dict(), parts, jobs)
    per = dict(zip([(e, s) for e in ("model", "constant") for s in ids], reports[2:],
                   strict=True))
    return {
        "protocol": result.config.protocol,
        "model": result.config.name,
        "calibration": result.calibration,
        "overall": reports[0],
        "constant": reports[1],
        "sessions": {names[s]: per[("model", s)] for s in ids},
        "sessions_constant": {names[s]: per[("constant", s)] for s in ids},
        "folds": [{"fold": f.split.fold, "description": f.split.description,
                   "n_train": len(f.split.train), "n_test": len(f.split.test),
                   "selected": getattr(f.model, "selected", None),
                   "temperature": f.temperature, "output_spread_m": f.output_spread_m,
                   "walk_looseness": f.walk_looseness,
                   "blend_ridge_weight": f.blend_weight,
                   "target_offset_check": f.adapt_check or None,
                   "offset_m": f.offset_m,
                   "best_iteration": f.best_iteration,
                   "stopped_iteration": f.stopped_iteration,
                   "held_out_loss": [[i, v] for i, v in f.held_out_curve],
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
