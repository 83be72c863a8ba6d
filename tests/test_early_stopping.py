"""Early stopping: the held-out part of a fold, the best checkpoint kept, the stopping
iteration reported, the same bits twice; training says its pace before it starts; an
interrupted --out can be discarded with --force."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from support.sessions import write_synthetic_session

from host.learning.config import TrainConfig
from host.learning.early_stopping import (
    BestCheckpoint,
    check_sample,
    held_out_loss,
    held_out_part,
)
from host.learning.preparation import load_windows
from host.learning.protocol import run_protocol
from host.learning.splits import make_splits
from host.learning.training import _check_rows, set_determinism
from host.train.__main__ import RESUME_FILE, main

pytestmark = pytest.mark.slow  # trains models


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sessions")
    write_synthetic_session(root / "a", n_ticks=400, seed=1)
    write_synthetic_session(root / "b", n_ticks=400, seed=2)
    return root


def _cfg(**kw) -> TrainConfig:  # noqa: ANN003
    base = dict(model="fcn", protocol="blocked", iterations=300, batch_size=32,
                eval_every=50, threads=1, n_folds=2, lr=0.05, patience=2, check_every=5,
                held_out_share=0.2)
    return TrainConfig(**{**base, **kw})


def test_the_held_out_part_is_each_sessions_latest_share_purged(data: Path) -> None:
    _, windows = load_windows(data, _cfg())
    split = make_splits(windows, "blocked", n_folds=2)[0]
    fit, held = held_out_part(windows, split.train, "blocked", 0.2)
    assert len(np.intersect1d(fit, held)) == 0 and set(held) <= set(split.train)
    for s in np.unique(windows.session[split.train]):
        train_s = split.train[windows.session[split.train] == s]
        held_s, fit_s = held[windows.session[held] == s], fit[windows.session[fit] == s]
        assert len(held_s) == round(0.2 * len(train_s))
        # the latest windows, and no fitted window within W ticks of them
        assert windows.end_tick[held_s].min() > windows.end_tick[fit_s].max()
        gap = (windows.end_tick[held_s].min() - windows.window + 1) - windows.end_tick[fit_s].max()
        assert gap > windows.window
    # under paper a random share of each session, the rest fitted
    fit_p, held_p = held_out_part(windows, split.train, "paper", 0.2)
    assert len(fit_p) + len(held_p) == len(split.train)
    assert not np.array_equal(np.sort(held_p), held_p[np.argsort(windows.end_tick[held_p])])
    # share 0: nothing held out
    assert len(held_out_part(windows, split.train, "blocked", 0.0)[1]) == 0
    assert len(check_sample(np.arange(10_000), 100)) == 100


def test_several_pieces_hold_out_the_end_of_each_stretch_purged(data: Path) -> None:
    _, windows = load_windows(data, _cfg())
    split = make_splits(windows, "blocked", n_folds=2)[1]  # trains on each session's start
    fit, held = held_out_part(windows, split.train, "blocked", 0.2, pieces=3)
    assert len(np.intersect1d(fit, held)) == 0 and set(fit) | set(held) <= set(split.train)
    for s in np.unique(windows.session[split.train]):
        train_s = split.train[windows.session[split.train] == s]
        order = train_s[np.argsort(windows.end_tick[train_s])]
        held_s, fit_s = held[windows.session[held] == s], fit[windows.session[fit] == s]
        # three held-out runs, each the last fifth of one third of the session's windows
        expected = np.concatenate([t[-round(0.2 * len(t)):] for t in np.array_split(order, 3)])
        assert np.array_equal(np.sort(held_s), np.sort(expected))
        runs = np.split(np.sort(windows.end_tick[held_s]),
                        np.flatnonzero(np.diff(np.sort(windows.end_tick[held_s])) > 1) + 1)
        assert len(runs) == 3
        # no fitted window's ticks come within W ticks of any held-out run's
        start, end = windows.end_tick[fit_s] - windows.window + 1, windows.end_tick[fit_s]
        for run in runs:
            lo, hi = run.min() - windows.window + 1, run.max()
            assert np.all((end < lo - windows.window) | (start > hi + windows.window))
        # and nothing else is dropped: every training window is held, fitted or purged
        assert len(fit_s) >= len(train_s) - len(held_s) - 3 * 4 * windows.window
    # one piece (the default) is the session's latest share, every window ending more
    # than W ticks before it fitted: the windows the check took before pieces existed
    fit, held = held_out_part(windows, split.train, "blocked", 0.2)
    for s in np.unique(windows.session[split.train]):
        train_s = split.train[windows.session[split.train] == s]
        order = train_s[np.argsort(windows.end_tick[train_s])]
        tail = order[-round(0.2 * len(order)):]
        first = windows.end_tick[tail].min() - windows.window + 1
        assert np.array_equal(held[windows.session[held] == s], np.sort(tail))
        assert np.array_equal(fit[windows.session[fit] == s], np.sort(
            order[windows.end_tick[order] < first - windows.window]))


def test_more_pieces_than_windows_leaves_the_session_to_the_fit(data: Path) -> None:
    _, windows = load_windows(data, _cfg())
    few = np.flatnonzero(windows.session == 0)[:3]
    fit, held = held_out_part(windows, few, "blocked", 0.5, pieces=5)
    assert np.array_equal(fit, few) and len(held) == 0


def test_held_out_pieces_is_a_training_setting() -> None:
    from host.core.errors import InputError

    with pytest.raises(InputError, match="held_out_pieces must be at least 1"):
        _cfg(held_out_pieces=0).validate("config.json")


def test_best_checkpoint_keeps_the_lowest_and_stops_after_patience() -> None:
    model = torch.nn.Linear(2, 2)
    best = BestCheckpoint(patience=2)
    assert not best.update(model, 10, 1.0)
    kept = {k: v.clone() for k, v in model.state_dict().items()}
    with torch.no_grad():
        model.weight += 1
    assert not best.update(model, 20, 1.5)
    assert best.update(model, 30, 1.2)  # two checks without a new lowest
    best.restore(model)
    assert all(torch.equal(v, kept[k]) for k, v in model.state_dict().items())
    again = BestCheckpoint.from_state(2, best.state())
    assert (again.iteration, again.loss, again.losses) == (10, 1.0, best.losses)


def test_a_fold_stops_early_with_its_best_weights_and_the_same_bits_twice(data: Path) -> None:
    _, windows = load_windows(data, _cfg())
    runs = []
    for _ in range(2):
        set_determinism(0, 1)
        runs.append(run_protocol(windows, _cfg(), progress=False))
    for fold in runs[0].folds:
        assert fold.stopped_iteration < 300  # the ceiling was not reached
        losses = dict(fold.held_out_curve)
        assert fold.best_iteration == min(losses, key=losses.get)
        assert fold.stopped_iteration == max(losses)
        assert fold.stopped_iteration - fold.best_iteration == 2 * 5  # patience x every
    for a, b in zip(*(r.folds for r in runs), strict=True):
        for k, v in a.model.state_dict().items():
            assert torch.equal(v, b.model.state_dict()[k]), k
        assert (a.best_iteration, a.stopped_iteration) == (b.best_iteration, b.stopped_iteration)
    # the weights returned are the best check's: their held-out loss is the lowest seen
    fold = runs[0].folds[0]
    train = windows.subset(fold.split.train)
    x = torch.from_numpy(fold.normaliser.apply(train.x_dbm))
    y = torch.from_numpy(fold.bins.label(train.y_m))
    rows = torch.from_numpy(_check_rows(windows, fold.split.train, _cfg())[1])
    assert held_out_loss(fold.model, x[rows], y[rows], metric=_cfg().stop_metric) == pytest.approx(
        min(v for _, v in fold.held_out_curve), rel=1e-6)


def test_patience_0_runs_every_iteration_as_before(data: Path) -> None:
    _, windows = load_windows(data, _cfg())
    set_determinism(0, 1)
    fixed = run_protocol(windows, _cfg(patience=0, iterations=40), progress=False)
    assert all(f.stopped_iteration == 40 and f.best_iteration is None for f in fixed.folds)


def test_the_tool_says_its_pace_and_each_folds_stop(data: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "run"
    argv = ["--data", str(data), "--model", "fcn", "--protocol", "blocked", "--folds", "2",
            "--iterations", "300", "--batch-size", "32", "--lr", "0.05", "--threads", "1",
            "--patience", "2", "--check-every", "5", "--no-plots", "--out", str(out)]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "s an iteration here" in err and "2 fold(s) x at most 300 iterations" in err
    assert "fcn blocked fold 1/2: stopped early at iteration" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert all(f["stopped_iteration"] < 300 and f["best_iteration"] for f in metrics["folds"])
    # an interrupted run in --out: refused without --force, discarded with it
    (out / RESUME_FILE).write_bytes(b"left by a Ctrl-C")
    assert main(argv) == 2
    assert "--force to start afresh" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0 and not (out / RESUME_FILE).exists()
    assert main([*argv, "--force", "--resume"]) == 2
    config = json.loads((out / "config.json").read_text())
    assert (config["held_out_pieces"], config["stop_metric"]) == (1, "bin-error")
    capsys.readouterr()
    with pytest.raises(SystemExit) as refused:
        main([*argv, "--force", "--held-out-pieces", "0"])
    assert refused.value.code == 2 and "--held-out-pieces" in capsys.readouterr().err


def test_the_bin_error_check_is_the_mean_distance_to_the_true_bin() -> None:
    class Fixed(torch.nn.Module):  # logits peaked at bin 2 for every window
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.nn.functional.one_hot(torch.full((len(x),), 2), 5).float()

    x = torch.zeros((4, 20, 5))
    labels = torch.tensor([2, 3, 0, 4])
    assert held_out_loss(Fixed(), x, labels, metric="bin-error") == (0 + 1 + 2 + 2) / 4
    assert held_out_loss(Fixed(), x, labels) > 0  # the cross-entropy


def test_a_bad_stop_metric_names_the_choices() -> None:
    with pytest.raises(Exception, match="unknown stop_metric 'mae'"):
        TrainConfig.from_dict({"stop_metric": "mae"})
