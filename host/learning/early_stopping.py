"""Stop when learning stops: a held-out part of each training fold, checked as training goes.

A fold's training windows are split once more: most are fitted, a share (`share`) is
held out and only scored. Every `every` iterations the model's mean cross-entropy on
the held-out windows is measured; the weights with the lowest so far are kept, and
training stops once `patience` checks in a row brought no new lowest. The iteration
count is then a ceiling, and the model a fold returns is its best checkpoint, not its
last. `patience` 0 turns this off: every iteration runs and the last weights are kept
(the authors' fixed 3 000 iterations under the `paper` protocol).

Which windows are held out follows the protocol, so the check is no easier than the
test it stands in for: under `paper` (a random split of overlapping windows) a random
share of each session's training windows; under `blocked` and `loso` the latest share
of each of `pieces` equal stretches of each training session in time, with the fitted
windows that overlap them (within W ticks) dropped, as the test folds purge theirs.
One stretch (the default) holds out the session's end alone; several sample the whole
recording, as the test folds do, which on simulated sessions (one of them two
recordings appended) stopped no better (docs/performance.md, "Where the held-out part
comes from").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from host.learning.dataset import WindowSet
from host.learning.splits import purged, tick_span

# The held-out check scores at most this many windows (evenly spread over the held-out
# part): a fold of a simulated training set holds ~80 000, and scoring all of them at
# every check would cost as much as the training between checks.
CHECK_WINDOWS = 8192


@dataclass(frozen=True)
class StopRule:
    """When a gradient fit stops (TrainConfig's patience, held_out_share, check_every)."""

    patience: int  # checks without a new lowest held-out loss before stopping; 0: never
    share: float  # of each fold's training windows held out for the check
    every: int  # iterations between checks
    metric: str = "loss"  # STOP_METRICS

    @property
    def active(self) -> bool:
        return self.patience > 0 and self.share > 0


def held_out_part(windows: WindowSet, train: np.ndarray, protocol: str, share: float,
                  seed: int = 0, pieces: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(fitted, held out) index arrays from a fold's training windows `train`.

    Under `blocked` and `loso` each session's training windows are cut into `pieces`
    stretches of equal count in time and the latest `share` of each stretch is held out
    (`pieces` 1: the session's latest share), every fitted window overlapping a held-out
    stretch (within W ticks) dropped. A session with fewer than two training windows
    gives none to the check."""
    if share <= 0 or not len(train):
        return train, train[:0]
    rng = np.random.default_rng(seed)
    fit, held = [], []
    for s in np.unique(windows.session[train]):
        members = train[windows.session[train] == s]
        n_held = int(round(share * len(members)))
        if len(members) < 2 or n_held < 1:
            fit.append(members)
            continue
        if protocol == "paper":
            shuffled = rng.permutation(members)
            held.append(shuffled[:n_held])
            fit.append(shuffled[n_held:])
            continue
        order = members[np.argsort(windows.end_tick[members], kind="stable")]
        tails = [t[-max(1, int(round(share * len(t)))):]
                 for t in np.array_split(order, pieces) if len(t) > 1]
        if not tails:  # more pieces than the session has windows to split
            fit.append(members)
            continue
        # what is fitted lies more than W ticks from every held-out run (the runs too)
        kept = order
        for tail in tails:
            kept = purged(windows, kept, *tick_span(windows, tail), windows.window)
        fit.append(kept)
        held.append(np.concatenate(tails))
    return _joined(fit), _joined(held)


def _joined(parts: list[np.ndarray]) -> np.ndarray:
    return np.sort(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)


def check_sample(held: np.ndarray, limit: int = CHECK_WINDOWS) -> np.ndarray:
    """At most `limit` of the held-out indices, evenly spaced (deterministic)."""
    if len(held) <= limit:
        return held
    return held[np.linspace(0, len(held) - 1, limit).round().astype(np.int64)]


# What a check measures on the held-out windows (TrainConfig.stop_metric): the mean
# cross-entropy of the true bin, or the mean distance in bins between the arg-max bin and
# the true one (the error every figure reports, in bins; blind to over-confidence, which
# the calibration's temperature corrects afterwards).
STOP_METRICS = ("loss", "bin-error")


def held_out_loss(model: torch.nn.Module, x: torch.Tensor, labels: torch.Tensor,
                  batch: int = 4096, metric: str = "loss") -> float:
    """The model's mean `metric` on held-out windows (no gradient)."""
    was_training = model.training
    model.eval()
    total = 0.0
    with torch.no_grad():
        for i in range(0, len(x), batch):
            logits, truth = model(x[i:i + batch]), labels[i:i + batch]
            if metric == "loss":
                total += float(torch.nn.functional.cross_entropy(logits, truth,
                                                                 reduction="sum"))
            else:
                total += float((logits.argmax(1) - truth).abs().sum())
    model.train(was_training)
    return total / max(1, len(x))


class BestCheckpoint:
    """The lowest held-out loss so far, the weights and iteration that had it, and how
    many checks since. Its `state()` is plain tensors and numbers (a resume file)."""

    def __init__(self, patience: int) -> None:
        self.patience = patience
        self.loss = float("inf")
        self.iteration = 0
        self.weights: dict[str, torch.Tensor] | None = None
        self.since = 0
        self.losses: list[tuple[int, float]] = []

    def update(self, model: torch.nn.Module, iteration: int, loss: float) -> bool:
        """Record a check; True when training should stop."""
        self.losses.append((iteration, loss))
        if loss < self.loss:
            self.loss, self.iteration, self.since = loss, iteration, 0
            self.weights = {k: v.detach().clone() for k, v in model.state_dict().items()}
            return False
        self.since += 1
        return self.since >= self.patience

    def restore(self, model: torch.nn.Module) -> None:
        """Put the best weights back into `model` (nothing to do before the first check)."""
        if self.weights is not None:
            model.load_state_dict(self.weights)

    def state(self) -> dict[str, object]:
        return {"loss": self.loss, "iteration": self.iteration, "since": self.since,
                "weights": self.weights or {},
                "losses": [[i, v] for i, v in self.losses]}

    @classmethod
    def from_state(cls, patience: int, state: dict[str, object]) -> BestCheckpoint:
        best = cls(patience)
        best.loss = float(state["loss"])  # type: ignore[arg-type]
        best.iteration = int(state["iteration"])  # type: ignore[call-overload]
        best.since = int(state["since"])  # type: ignore[call-overload]
        best.weights = dict(state["weights"]) or None  # type: ignore[call-overload]
        best.losses = [(int(i), float(v)) for i, v in state["losses"]]  # type: ignore[attr-defined]
        return best
