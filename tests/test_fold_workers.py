"""A protocol's folds fitted in worker processes (run_protocol's `jobs`) give the same
bits as one after the other here: weights, stopping points, test probabilities, the
calibration chosen on them and the summary."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from support.sessions import write_synthetic_session

from host.learning.config import TrainConfig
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


def test_folds_fitted_in_workers_are_the_folds_fitted_here(data: Path) -> None:
    cfg = _cfg()
    _, windows = load_windows(data, cfg)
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
    assert json.dumps(summarise(here), sort_keys=True, default=str) == json.dumps(
        summarise(workers), sort_keys=True, default=str)


def test_a_closed_form_recipe_and_an_interruptible_run_stay_in_this_process(
        data: Path) -> None:
    """Nothing to gain from workers for a closed-form fit, and Ctrl-C's state is one fold
    here: both run one after another whatever `jobs` says (no worker is started)."""
    import host.learning.protocol as protocol

    def refuse(*_: object, **__: object) -> None:
        raise AssertionError("a worker pool was started")

    saved = protocol.fit_folds_in_workers
    protocol.fit_folds_in_workers = refuse  # type: ignore[assignment]
    try:
        cfg = _cfg(model="ctxridge", iterations=0, model_kwargs={"contexts": [1, 10]})
        _, windows = load_windows(data, cfg)
        assert run_protocol(windows, cfg, progress=False, jobs=2).final is not None
        cfg = _cfg(iterations=20)
        assert run_protocol(windows, cfg, progress=False, jobs=2,
                            catch_interrupt=True).final is not None
    finally:
        protocol.fit_folds_in_workers = saved
