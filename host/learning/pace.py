"""How long training will take, said before it starts: one iteration's pace, measured.

`iteration_pace` times a few optimiser steps of a copy of the model on a batch of the
run's own shape (an iteration's time does not depend on the values), with the random
state put back afterwards, so measuring changes nothing the run then computes.
host.learning.training prints the estimate from it before the first fold, and
`python -m host.bench train` reports the same measurement beside the machine's
dense-matmul rate.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from host.learning.config import TrainConfig
from host.learning.dataset import WindowSet
from host.learning.models import build_model

PACE_ITERATIONS = 8  # timed, after PACE_WARMUP untimed ones
PACE_WARMUP = 2


@dataclass(frozen=True)
class Pace:
    """Seconds per training iteration, from `timed` iterations at batch `batch`."""

    seconds: float
    timed: int
    batch: int


def iteration_pace(model: torch.nn.Module, x: np.ndarray, n_bins: int, batch: int,
                   lr: float = 1e-3, iterations: int = PACE_ITERATIONS,
                   warmup: int = PACE_WARMUP,
                   between: Callable[[], object] | None = None) -> Pace:
    """The median time of one Adam step on cross-entropy (forward, backward, clipping,
    update) of a copy of `model` on `batch` windows drawn from x (N, W, nodes).
    `between` runs untimed after each timed step (a benchmark's reference measurement,
    interleaved so that both see the same minute of a shared machine)."""
    probe = copy.deepcopy(model)
    opt = torch.optim.Adam(probe.parameters(), lr=lr)
    rows = np.resize(np.arange(len(x)), batch)  # x repeated when it holds fewer windows
    xt = torch.from_numpy(np.ascontiguousarray(x[rows], dtype=np.float32))
    yt = torch.from_numpy((rows % n_bins).astype(np.int64))
    times = []
    with torch.random.fork_rng(devices=[]):  # dropout draws leave the run's stream as it was
        probe.train()
        for i in range(warmup + iterations):
            start = time.perf_counter()
            opt.zero_grad()
            loss = torch.nn.functional.cross_entropy(probe(xt), yt)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(probe.parameters(), 10.0)
            opt.step()
            if i >= warmup:
                times.append(time.perf_counter() - start)
                if between is not None:
                    between()
    return Pace(float(np.median(times)), iterations, batch)


def duration(seconds: float) -> str:
    """'45 s', '12 min', '1 h 15 min'."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    minutes = int(round(seconds / 60))
    return f"{minutes} min" if minutes < 60 else f"{minutes // 60} h {minutes % 60} min"


def estimate_line(name: str, pace: Pace, folds: int, iterations: int,
                  early_stopping: bool, workers: int = 1) -> str:
    """What the run will cost at this pace, as one line for the terminal; with
    `workers` > 1 the folds run that many at a time (each at about this pace)."""
    workers = max(1, min(workers, folds))
    total = pace.seconds * math.ceil(folds / workers) * iterations
    ceiling = "at most " if early_stopping else ""
    sooner = "; early stopping usually ends each fold sooner" if early_stopping else ""
    side = f", {workers} at a time" if workers > 1 else ""
    return (f"{name}: {pace.seconds:.3f} s an iteration here (batch {pace.batch}, median "
            f"of {pace.timed}); {folds} fold(s){side} x {ceiling}{iterations} iterations: "
            f"{ceiling}{duration(total)}{sooner}")


@dataclass(frozen=True)
class Product:
    """One matrix product of an LSTM layer's training step: (m x k) @ (k x n), `count`
    times an iteration."""

    layer: int
    name: str
    m: int
    k: int
    n: int
    count: int

    @property
    def flops(self) -> int:
        return 2 * self.m * self.k * self.n * self.count


def lstm_products(model: torch.nn.Module, batch: int, steps: int) -> list[Product]:
    """The matrix products inside the model's LSTM layers for one training iteration of
    `batch` windows of `steps` ticks, as a cuDNN-style kernel lays them out: forward, the
    input projection of every step at once and the recurrent product step by step;
    backward, the gradient through the recurrence step by step, and the input gradient
    and both weight gradients over every step at once. Their FLOPs are
    2·4H(I + H) per window, step and layer forward and twice that backward."""
    out: list[Product] = []
    every = batch * steps
    index = -1  # the layer's position among all the model's LSTM layers
    for lstm in (m for m in model.modules() if isinstance(m, torch.nn.LSTM)):
        hidden, directions = lstm.hidden_size, 2 if lstm.bidirectional else 1
        gates = 4 * hidden
        for layer in range(lstm.num_layers):
            width = lstm.input_size if layer == 0 else hidden * directions
            index += 1
            for _ in range(directions):
                out += [Product(index, "input projection", every, width, gates, 1),
                        Product(index, "recurrent", batch, hidden, gates, steps),
                        Product(index, "grad through recurrence", batch, gates, hidden, steps),
                        Product(index, "grad of input", every, gates, width, 1),
                        Product(index, "grad of input weights", width, every, gates, 1),
                        Product(index, "grad of recurrent weights", hidden, every, gates, 1)]
    return out


def training_flops(model: torch.nn.Module, x: np.ndarray, n_bins: int) -> float:
    """Floating-point operations of one training iteration on the windows x: PyTorch's
    FLOP counter for the matrix products and convolutions it sees, plus the LSTM layers'
    own products (`lstm_products`), which it does not (aten.lstm runs them inside one
    CPU kernel)."""
    from torch.utils.flop_counter import FlopCounterMode

    probe = copy.deepcopy(model)
    xt = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
    yt = torch.from_numpy(np.arange(len(x)) % n_bins)
    with torch.random.fork_rng(devices=[]), FlopCounterMode(display=False) as counter:
        torch.nn.functional.cross_entropy(probe(xt), yt).backward()
    recurrent = sum(p.flops for p in lstm_products(probe, int(xt.shape[0]), int(xt.shape[1])))
    return float(counter.get_total_flops() + recurrent)


def run_pace(windows: WindowSet, cfg: TrainConfig) -> Pace:
    """One training iteration's time for cfg's model on windows of this shape (what
    host.learning.protocol states before the first fold)."""
    with torch.random.fork_rng(devices=[]):  # the folds' initial weights stay the same
        model = build_model(cfg.model, window=windows.window,
                            n_nodes=windows.x_dbm.shape[2], n_bins=cfg.n_bins,
                            **cfg.model_kwargs)
    return iteration_pace(model, windows.x_dbm[:cfg.batch_size], cfg.n_bins,
                          min(cfg.batch_size, len(windows)), cfg.lr)
