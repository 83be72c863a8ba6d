"""A function over independent items, side by side in forked worker processes.

Training's parallel parts (the folds' fits, the calibration's filter passes per fold)
each depend on inputs the parent already holds: windows and probabilities of hundreds
of megabytes. Forked workers read those inputs as the parent holds them (shared
copy-on-write) instead of receiving a pickled copy each; only an item's index goes to
a worker and its result comes back pickled. Forking after torch has run is what
torch's own DataLoader workers do on Linux. A pure function gives the same bits in a
worker as here, so `jobs` changes the wall time, not the result.

A fork copies only the forking thread: a lock another thread held at that moment (an
output buffer, a message thread's) stays held in the child, which can then wait for it
forever (a pytest-xdist worker's execnet threads did exactly that). So the workers are
forked only from a process running one thread (`python -m host.release`, `make model`);
anywhere else the items run here, one after another, with the same results. The count
is of every thread running Python, not only `threading`'s: execnet starts its receiver
with `_thread.start_new_thread`, which `threading.active_count()` does not see.
"""

from __future__ import annotations

import multiprocessing
import sys
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

# What the forked workers call: set just before the pool starts, inherited by fork.
_SHARED: tuple[Callable[[Any], Any], Sequence[Any]] | None = None


def fork_is_safe() -> bool:
    """Whether this process runs one Python thread, however it was started (the numerical
    libraries' native pools hold no Python lock; training keeps them on one thread,
    host.learning.training.set_determinism)."""
    return len(sys._current_frames()) == 1


def _call(index: int) -> tuple[int, Any]:
    assert _SHARED is not None, "forked worker started without its inputs"
    fn, items = _SHARED
    return index, fn(items[index])


def forked_map(fn: Callable[[T], R], items: Sequence[T], jobs: int,
               order: Sequence[int] | None = None,
               each: Callable[[int, R], None] | None = None) -> list[R]:
    """[fn(item) for item in items], `jobs` at a time in forked workers (one job, or one
    item: here). `order`: the indices in the order to hand them out (the longest first
    keeps the last round short); `each(index, result)` is called here as results come
    back. Not re-entrant: a worker does not start workers of its own. Only from a
    process running one thread (module note); otherwise here."""
    global _SHARED
    indices = list(range(len(items)) if order is None else order)
    if jobs <= 1 or len(items) <= 1 or _SHARED is not None or not fork_is_safe():
        results = {}
        for i in indices:
            results[i] = fn(items[i])
            if each is not None:
                each(i, results[i])
        return [results[i] for i in range(len(items))]
    out: dict[int, R] = {}
    _SHARED = (fn, items)
    try:
        with multiprocessing.get_context("fork").Pool(min(jobs, len(items))) as pool:
            for index, result in pool.imap_unordered(_call, indices):
                out[index] = result
                if each is not None:
                    each(index, result)
    finally:
        _SHARED = None
    return [out[i] for i in range(len(items))]
