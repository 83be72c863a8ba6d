"""Training's terminal output: the estimate up front, a bar per fold, how each fold ended.

A gradient-trained model gets one bar per fold, named after the model with its fold
(`lstm blocked fold 2/5: 340/3000 it`), and a line when a fold stops early; a
closed-form recipe (the default one) one bar counting folds, with an estimate of the
rest after the first. Everything goes to stderr, so stdout keeps the summary alone.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from tqdm import tqdm

from host.learning.pace import Pace, duration, estimate_line

# No tqdm monitor thread: training forks its workers only from a process with one thread
# (host.learning.forked), and the monitor only retunes a bar's refresh.
tqdm.monitor_interval = 0


class FoldBars:
    """Bars for `n_folds` folds plus an optional refit of model `name`."""

    def __init__(self, name: str, protocol: str, n_folds: int, refit: bool, iterations: int,
                 enabled: bool = True) -> None:
        self.name, self.protocol, self.n_folds = name, protocol, n_folds
        self.total = n_folds + int(refit)
        self.iterations = iterations
        self.enabled = enabled
        self._started = time.monotonic()
        self._count: tqdm | None = None
        self._bar: tqdm | None = None
        self._done = 0

    def estimate(self, pace: Pace, early_stopping: bool, workers: int = 1) -> None:
        """The whole run's cost at the measured pace, before the first fold."""
        self.write(estimate_line(self.name, pace, self.total, self.iterations, early_stopping,
                                 workers))

    def write(self, line: str) -> None:
        if self.enabled:
            tqdm.write(line, file=sys.stderr)

    def label(self, fold: int) -> str:
        if fold >= self.n_folds:
            return f"{self.name} refit on every window"
        return f"{self.name} {self.protocol} fold {fold + 1}/{self.n_folds}"

    def start(self, fold: int, gradient: bool) -> tqdm | None:
        """The bar a gradient fit updates per iteration (None for a closed-form fold)."""
        if not self.enabled:
            return None
        if gradient:
            self._bar = tqdm(total=self.iterations, desc=self.label(fold), unit="it",
                             file=sys.stderr, leave=False)
            return self._bar
        if self._count is None:
            self._count = tqdm(total=self.total, desc=f"{self.name} {self.protocol}",
                               unit="fold", file=sys.stderr)
        self._count.set_postfix_str(self.label(fold))
        return None

    def ended(self, fold: int, result: Any) -> None:
        """Say how a gradient fit ended (also for folds fitted in worker processes)."""
        took = time.monotonic() - self._started
        best = getattr(result, "best_iteration", None)
        stopped = getattr(result, "stopped_iteration", None)
        if best is None:
            how = f"{stopped} iterations"
        elif stopped is not None and stopped >= self.iterations:  # ran to the ceiling
            how = f"all {self.iterations} iterations, kept the weights of {best}"
        else:
            how = (f"stopped early at iteration {stopped} of {self.iterations}, "
                   f"kept the weights of {best}")
        self.write(f"{self.label(fold)}: {how} ({duration(took)} so far)")

    def finish(self, fold: int, result: Any) -> None:
        """Close the fold's bar and say how it ended."""
        self._done += 1
        if self._bar is not None:
            self._bar.close()
            self._bar = None
            self.ended(fold, result)
        if self._count is not None:
            self._count.update(1)
            if self._done == 1 and self.total > 1:
                rest = (time.monotonic() - self._started) * (self.total - 1)
                self.write(f"{self.name}: the first fold took "
                           f"{duration(time.monotonic() - self._started)}; about "
                           f"{duration(rest)} for the other {self.total - 1}")

    def close(self) -> None:
        for bar in (self._bar, self._count):
            if bar is not None:
                bar.close()
