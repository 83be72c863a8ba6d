"""The release's independent jobs on every core: simulated sessions, held-out replays.

Each simulated session and each held-out layout depends on its own seed alone, so they
can run side by side in worker processes and give the same bytes as one after the
other (tests/test_release.py compares the two). Workers are started with `spawn`, so
none inherits the parent's torch or onnxruntime thread pools half-initialised, and
each is a library call returning its value; with one job everything runs in this
process.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

T = TypeVar("T")


def available_cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def run_jobs(job: Callable[..., T], arguments: Iterable[tuple[Any, ...]], jobs: int,
             time_shared: bool = False) -> list[T]:
    """job(*a) for each a, in order, over `jobs` worker processes (1: here).
    `time_shared`: one worker per job, sharing the `jobs` cores, for jobs of equal
    length: five 30-minute replays in rounds of two leave a core idle for the whole last
    round, while five at once finish together (the same results either way)."""
    todo = list(arguments)
    if jobs <= 1 or len(todo) <= 1:
        return [job(*a) for a in todo]
    context = multiprocessing.get_context("spawn")
    saved = {var: os.environ.get(var) for var in _THREAD_VARS}
    # The workers' numerical libraries on one thread each (the workers share the cores);
    # set before they start, since a spawned worker imports numpy before anything else.
    os.environ.update({var: "1" for var in _THREAD_VARS})
    try:
        workers = len(todo) if time_shared else min(jobs, len(todo))
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            return list(pool.map(job, *zip(*todo, strict=True)))
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
