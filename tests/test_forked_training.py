"""Training's parallel parts in forked workers (host.learning.forked; run_protocol's
`jobs`) give the same bits as one after the other here: the folds' weights, stopping
points and test probabilities, the calibration chosen on them and the summary.

Workers are forked only from a process running one thread, and a pytest-xdist worker
runs several (a child forked from one hung on a lock held at the fork): the comparisons
run in a fresh `python` of their own, as `python -m host.release` runs."""

from __future__ import annotations

import _thread
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import torch
from support.sessions import write_synthetic_session

from host.learning.config import TrainConfig
from host.learning.forked import fork_is_safe, forked_map
from host.learning.pace import Pace, estimate_line
from host.learning.preparation import load_windows
from host.learning.protocol import run_protocol, summarise
from host.learning.training import set_determinism

pytestmark = pytest.mark.slow  # trains models


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sessions")
    for k in range(3):
        write_synthetic_session(root / f"s{k}", n_ticks=400, seed=k + 1)
    return root


def _cfg(**kw) -> TrainConfig:  # noqa: ANN003
    base = dict(model="fcn", protocol="loso", iterations=200, batch_size=32, eval_every=50,
                threads=1, lr=0.05, patience=2, check_every=5, held_out_share=0.2,
                refit=True, track=True)
    return TrainConfig(**{**base, **kw})


def _in_a_fresh_process(function: str, *args: str) -> None:
    """Run this module's `function(*args)` in a new single-threaded interpreter."""
    here = Path(__file__).resolve().parent
    code = (f"import sys; sys.path[:0] = [{str(here)!r}]; import threading; "
            f"from host.learning.forked import fork_is_safe; assert fork_is_safe(); "
            f"from test_forked_training import {function}; {function}(*sys.argv[1:])")
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True,
                          text=True, timeout=300, cwd=here.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_folds_fitted_in_workers_are_the_folds_fitted_here(data: Path) -> None:
    _in_a_fresh_process("compare_jobs", str(data))


def compare_jobs(data: str) -> None:
    """run_protocol with one job and with two, the same bits (in a fresh process)."""
    assert fork_is_safe()
    cfg = _cfg()
    _, windows = load_windows(Path(data), cfg)
    runs = []
    for jobs in (1, 2):
        set_determinism(cfg.seed, cfg.threads)
        runs.append(run_protocol(windows, cfg, progress=False, jobs=jobs))
    here, workers = runs
    assert len(here.folds) == len(workers.folds) == 3 and workers.refitted is not None
    for a, b in zip([*here.folds, here.final], [*workers.folds, workers.final], strict=True):
        assert a.split.fold == b.split.fold and np.array_equal(a.split.test, b.split.test)
        for k, v in a.model.state_dict().items():
            assert torch.equal(v, b.model.state_dict()[k]), k
        assert (a.best_iteration, a.stopped_iteration) == (b.best_iteration, b.stopped_iteration)
        if a.probabilities is not None:
            assert np.array_equal(a.probabilities, b.probabilities)
            assert np.array_equal(a.y_pred_m, b.y_pred_m)
    assert here.calibration == workers.calibration
    # and the summary's bootstraps in workers: the same numbers
    assert json.dumps(summarise(here), sort_keys=True, default=str) == json.dumps(
        summarise(workers, jobs=2), sort_keys=True, default=str)


def test_a_closed_form_recipe_and_an_interruptible_run_stay_in_this_process(
        data: Path) -> None:
    """Nothing to gain from workers for a closed-form fit, and Ctrl-C's state is one fold
    here: both fit their folds one after another whatever `jobs` says."""
    import host.learning.protocol as protocol

    def refuse(*_: object, **__: object) -> None:
        raise AssertionError("a worker pool was started")

    saved = protocol.forked_map
    protocol.forked_map = refuse  # type: ignore[assignment]
    try:
        cfg = _cfg(model="ctxridge", iterations=0, model_kwargs={"contexts": [1, 10]})
        _, windows = load_windows(data, cfg)
        assert run_protocol(windows, cfg, progress=False, jobs=2).final is not None
        cfg = _cfg(iterations=20)
        assert run_protocol(windows, cfg, progress=False, jobs=2,
                            catch_interrupt=True).final is not None
    finally:
        protocol.forked_map = saved


def test_the_estimate_up_front_counts_the_folds_run_side_by_side() -> None:
    pace = Pace(seconds=0.02, timed=8, batch=256)
    alone = estimate_line("lstm", pace, 5, 3000, True)
    assert "5 fold(s) x at most 3000 iterations: at most 5 min" in alone
    side = estimate_line("lstm", pace, 5, 3000, True, workers=2)  # 3 rounds of 60 s
    assert "5 fold(s), 2 at a time x at most 3000 iterations: at most 3 min" in side


def _square_with_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def test_forked_map_keeps_item_order_reports_each_and_runs_here_when_asked() -> None:
    _in_a_fresh_process("check_forked_map")


def test_forked_map_runs_here_beside_another_thread() -> None:
    """A pytest-xdist worker (or any process) with a second thread: no fork."""
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        assert not fork_is_safe()
        out = forked_map(_square_with_pid, [3, 1, 2], jobs=2)
        assert out == [(9, os.getpid()), (1, os.getpid()), (4, os.getpid())]
    finally:
        stop.set()
        other.join()


def test_a_thread_started_outside_threading_also_keeps_the_fork_away() -> None:
    """execnet (pytest-xdist) starts its receiver with _thread.start_new_thread, which
    threading.active_count() misses; a child forked beside it hung in CI."""
    started, stop = _thread.allocate_lock(), _thread.allocate_lock()
    started.acquire()
    stop.acquire()

    def wait() -> None:
        started.release()
        with stop:
            pass

    _thread.start_new_thread(wait, ())
    started.acquire()
    try:
        assert not fork_is_safe()
        assert forked_map(_square_with_pid, [3, 1], jobs=2) == [(9, os.getpid()),
                                                                (1, os.getpid())]
    finally:
        stop.release()


def check_forked_map() -> None:
    """forked_map's order, callback and nesting (in a fresh process)."""
    seen: list[int] = []
    out = forked_map(_square_with_pid, [3, 1, 2], jobs=2, order=[2, 0, 1],
                     each=lambda i, _: seen.append(i))
    assert [v for v, _ in out] == [9, 1, 4] and sorted(seen) == [0, 1, 2]
    assert all(pid != os.getpid() for _, pid in out)  # in workers
    here = forked_map(_square_with_pid, [3, 1], jobs=1)
    assert [v for v, _ in here] == [9, 1] and {pid for _, pid in here} == {os.getpid()}
    # a worker's own forked_map runs in that worker: no pool inside a pool
    nested = forked_map(lambda x: forked_map(_square_with_pid, [x], jobs=2)[0], [5, 6], 2)
    assert [v for v, _ in nested] == [25, 36]
