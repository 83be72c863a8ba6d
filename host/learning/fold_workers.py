"""A protocol's folds fitted side by side in worker processes (`jobs` > 1).

Each fold depends only on the windows, its split and the configuration: its weights
start from `torch.manual_seed(seed + fold)` and its batches from a generator seeded
with the recipe's seed, and every fit runs on `cfg.threads` threads in its own process
as it would here, so the folds come back bit for bit as one after the other would
give them (tests/test_fold_workers.py compares the two).

The workers are forked, not spawned: they read the windows the parent already holds
(often hundreds of megabytes, shared copy-on-write) instead of receiving a pickled copy
each. Forking after torch has run is what torch's own DataLoader workers do on Linux;
the fits here use one thread each. Each result (the fitted model, its test
predictions) comes back pickled. Folds are handed out largest training set first, so
the refit on every window does not start last.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable

from host.learning.config import TrainConfig
from host.learning.dataset import WindowSet
from host.learning.results import FoldResult
from host.learning.splits import Split
from host.learning.training import train_fold

# What the forked workers read: set before the pool starts, inherited by fork.
_SHARED: tuple[WindowSet, list[Split], TrainConfig] | None = None


def _fit(index: int) -> tuple[int, FoldResult]:
    assert _SHARED is not None, "fold worker started without its inputs"
    windows, splits, cfg = _SHARED
    return index, train_fold(windows, splits[index], cfg)


def fit_folds_in_workers(windows: WindowSet, splits: list[Split], cfg: TrainConfig,
                         jobs: int,
                         finished: Callable[[Split, FoldResult], None] | None = None
                         ) -> list[FoldResult]:
    """train_fold for every split, `jobs` at a time in forked workers, in split order;
    `finished(split, result)` is called here as each one comes back."""
    global _SHARED
    order = sorted(range(len(splits)), key=lambda i: -len(splits[i].train))
    results: dict[int, FoldResult] = {}
    _SHARED = (windows, splits, cfg)
    try:
        context = multiprocessing.get_context("fork")
        with context.Pool(min(jobs, len(splits))) as pool:
            for index, result in pool.imap_unordered(_fit, order):
                results[index] = result
                if finished is not None:
                    finished(splits[index], result)
    finally:
        _SHARED = None
    return [results[i] for i in range(len(splits))]
