"""Fitting one fold: normalisation, bins and the model on the fold's training part
(gradient steps, or one closed-form solve), then its test predictions, adapted to the
held-out session where the configuration asks. Ctrl-C during the gradient steps stops
after the iteration in hand with a state that continues bit for bit.

The protocol's loop over folds is host.learning.protocol's; the command line host.train's.
"""

from __future__ import annotations

import signal
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from host.core.session import SessionError
from host.learning.adaptation import (
    fit_target_offset,
    shift_bins,
    target_offset_check,
    with_target_offset,
)
from host.learning.config import TrainConfig
from host.learning.dataset import DistanceBins, Normaliser, WindowSet
from host.learning.early_stopping import (
    BestCheckpoint,
    check_sample,
    held_out_loss,
    held_out_part,
)
from host.learning.model_kind import DistanceNet
from host.learning.models import build_model
from host.learning.prediction import eval_point, predict_distance, predict_probabilities
from host.learning.results import FoldResult
from host.learning.splits import Split


def set_determinism(seed: int, threads: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed)
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)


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
                              "curve": f.curve, "best_iteration": f.best_iteration,
                              "stopped_iteration": f.stopped_iteration}
                             for f in self.folds],
                "current": self.state}


class DeferredInterrupt:
    """While active, a first Ctrl-C only sets `requested` (training stops after the
    iteration in hand, so the state saved is whole); a second one interrupts at once."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None

    def __enter__(self) -> DeferredInterrupt:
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


@dataclass
class GradientFit:
    """What a gradient fit ran: the test curve, the last iteration, and with early
    stopping the best checkpoint (its weights are already back in the model)."""

    curve: list[dict[str, float]]
    last_iteration: int
    best: BestCheckpoint | None = None


def _fit_gradient(model: DistanceNet, x_train: np.ndarray, labels: np.ndarray,
                  x_test: np.ndarray, y_test: np.ndarray, bins: DistanceBins,
                  cfg: TrainConfig, bar: tqdm | None,
                  resume: dict[str, Any] | None = None,
                  interrupt: DeferredInterrupt | None = None,
                  fit_rows: np.ndarray | None = None,
                  check_rows: np.ndarray | None = None) -> GradientFit:
    """Adam on cross-entropy with global-norm clipping; shuffled epochs of batches of
    the rows `fit_rows` of x_train (all of them when None). With `check_rows` (rows held
    out of the fit) and cfg.patience, stops early and keeps the best weights
    (host.learning.early_stopping). On Ctrl-C (through `interrupt`), raises
    TrainingInterrupted with the state after the last whole iteration; `resume`
    continues from such a state, bit for bit."""
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    # Cosine decay: the last iterations take small steps, so the weights kept do not
    # depend on where the last few noisy mini-batches happened to throw them.
    schedule = (torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.iterations)
                if cfg.lr_schedule == "cosine" else None)
    loss_fn = torch.nn.CrossEntropyLoss()
    gen = torch.Generator().manual_seed(cfg.seed)
    xt, yt = torch.from_numpy(x_train), torch.from_numpy(labels)
    rows = None if fit_rows is None else torch.from_numpy(fit_rows)
    n_fit = len(xt) if rows is None else len(rows)
    rule = cfg.stop_rule
    stopping = rule.active and check_rows is not None and len(check_rows) > 0
    if stopping:
        x_check, y_check = xt[torch.from_numpy(check_rows)], yt[torch.from_numpy(check_rows)]
    best = BestCheckpoint(rule.patience) if stopping else None
    batch = min(cfg.batch_size, n_fit)
    order, pos = torch.randperm(n_fit, generator=gen), 0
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
        if best is not None and resume.get("best"):
            best = BestCheckpoint.from_state(rule.patience, resume["best"])
        if bar is not None:
            bar.update(first - 1)
    it = first - 1
    for it in range(first, cfg.iterations + 1):
        if pos + batch > len(order):
            order, pos = torch.randperm(n_fit, generator=gen), 0
        idx = order[pos:pos + batch]
        if rows is not None:
            idx = rows[idx]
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
            curve.append(eval_point(model, x_test, y_test, bins, it))
        if best is not None and (it % rule.every == 0 or it == cfg.iterations):
            if best.update(model, it, held_out_loss(model, x_check, y_check,
                                                    metric=rule.metric)):
                if bar is not None:
                    bar.update(cfg.iterations - it)  # the ceiling's rest is not run
                break
        if interrupt is not None and interrupt.requested and it < cfg.iterations:
            raise TrainingInterrupted([], {
                "iteration": it, "model": model.state_dict(), "optimizer": opt.state_dict(),
                "schedule": schedule.state_dict() if schedule is not None else {},
                "generator": gen.get_state(), "torch_rng": torch.get_rng_state(),
                "order": order, "pos": pos, "curve": curve,
                "best": best.state() if best is not None else {}})
    if best is not None:
        best.restore(model)
    return GradientFit(curve, it, best)


def train_fold(windows: WindowSet, split: Split, cfg: TrainConfig,
               bar: tqdm | None = None, resume: dict[str, Any] | None = None,
               interrupt: DeferredInterrupt | None = None,
               trained: dict[str, Any] | None = None) -> FoldResult:
    """Fit normalisation, bins and the model on split.train; predict split.test.
    `trained` (a finished fold's saved weights and curve) skips the fitting.

    With cfg.adapt_method "offset", the held-out session's adaptation windows do not
    join training: the model's mean error on them is added to its test predictions."""
    offset_adapt = cfg.adapt_method in ("offset", "target-offset") and len(split.adapt) > 0
    train_idx = np.setdiff1d(split.train, split.adapt) if offset_adapt else split.train
    tested = split.tested_sessions(windows)
    train, test = windows.subset(train_idx, tested), windows.subset(split.test, tested)
    if len(train) == 0:
        raise SessionError(f"{split.protocol} fold {split.fold}: no training windows")
    normaliser = Normaliser.fit(train.x_dbm)
    bins = DistanceBins.fit(train.y_m, cfg.n_bins)
    x_train, x_test = normaliser.apply(train.x_dbm), normaliser.apply(test.x_dbm)
    torch.manual_seed(cfg.seed + split.fold)
    model = build_model(cfg.model, window=windows.window, n_nodes=windows.x_dbm.shape[2],
                        n_bins=cfg.n_bins, **cfg.model_kwargs)
    best_it: int | None = None
    stopped: int | None = None
    checks: list[tuple[int, float]] = []
    if trained is not None:
        model.load_state_dict(trained["model"])
        curve = list(trained["curve"])
        best_it, stopped = trained.get("best_iteration"), trained.get("stopped_iteration")
        if bar is not None:
            bar.update(cfg.iterations)
    elif model.capabilities.closed_form:
        model.fit_closed_form(torch.from_numpy(x_train), train.y_m, bins.centres,
                              # one time axis over sessions, so inner folds never straddle two
                              end_tick=train.session * 10**9 + train.end_tick)
        curve = [eval_point(model, x_test, test.y_m, bins, 0)] if len(test) else []
        if bar is not None:
            bar.update(cfg.iterations)
    else:
        fit_rows, check_rows = _check_rows(windows, train_idx, cfg)
        fit = _fit_gradient(model, x_train, bins.label(train.y_m), x_test, test.y_m, bins,
                            cfg, bar, resume, interrupt, fit_rows, check_rows)
        curve, stopped = fit.curve, fit.last_iteration
        if fit.best is not None:
            best_it, checks = fit.best.iteration, fit.best.losses
    model.eval()
    offset = 0.0
    adapt_check: dict[str, Any] = {}
    if offset_adapt and cfg.adapt_method == "target-offset":
        # The new session's target reads δ dB off (antenna, orientation, a re-seated
        # node): δ is the grid value whose predictions fit the adaptation windows best,
        # used only where the same adaptation helped inside the training sessions.
        adapt_check = target_offset_check(windows, train_idx, cfg)
        if adapt_check["use"]:
            offset = fit_target_offset(model, normaliser, bins,
                                       windows.subset(split.adapt, tested))
        x_test = normaliser.apply(with_target_offset(test.x_dbm, offset))
        offset_adapt = False  # the offset is in the input, not the output
    probs = predict_probabilities(model, x_test) if len(test) else None
    parts = ([predict_probabilities(m, x_test) for m in model.components()]
             if model.capabilities.mixture and len(test) else None)
    # The arg-max of the softmax is the logits' (exp is monotonic; same batches, same
    # logits), so the test windows go through the network once, not twice.
    pred = bins.centre(probs.argmax(axis=1)) if probs is not None else np.zeros(0)
    if offset_adapt:
        adapt = windows.subset(split.adapt, tested)
        offset = float(np.mean(adapt.y_m - predict_distance(model, normaliser.apply(adapt.x_dbm),
                                                            bins)))
        pred = pred + offset
        if probs is not None:
            probs = shift_bins(probs, offset / bins.width_m)
        if parts is not None:
            parts = [shift_bins(p, offset / bins.width_m) for p in parts]
    return FoldResult(split, model, normaliser, bins, pred, curve, probabilities=probs,
                      raw_pred_m=pred, offset_m=offset, components=parts,
                      adapt_check=adapt_check, best_iteration=best_it,
                      stopped_iteration=stopped, held_out_curve=checks)


def _check_rows(windows: WindowSet, train_idx: np.ndarray,
                cfg: TrainConfig) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Rows of the fold's training windows (positions in train_idx) to fit on and to
    check early stopping on; (None, None): no early stopping, fit on every row."""
    if not cfg.stop_rule.active:
        return None, None
    fit, held = held_out_part(windows, train_idx, cfg.protocol, cfg.held_out_share, cfg.seed,
                              cfg.held_out_pieces)
    if not len(held) or not len(fit):
        return None, None
    return np.searchsorted(train_idx, fit), np.searchsorted(train_idx, check_sample(held))
