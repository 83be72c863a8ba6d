"""host.train refuses bad values up front, says which sessions it used, refuses to mix
tick intervals unless asked, and a Ctrl-C saves a run that --resume finishes exactly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from support.sessions import write_synthetic_session

from host.learning.config import TrainConfig
from host.learning.preparation import load_windows
from host.learning.protocol import run_protocol
from host.learning.training import TrainingInterrupted
from host.train.__main__ import RESUME_FILE, main

pytestmark = pytest.mark.slow  # trains models, Ctrl-C in subprocesses


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sessions")
    write_synthetic_session(root / "a", n_ticks=300, seed=1)
    write_synthetic_session(root / "b", n_ticks=300, seed=2)
    return root


@pytest.mark.parametrize("argv, says", [
    (["--iterations", "0"], "--iterations: '0' is not a positive integer"),
    (["--batch-size", "0"], "--batch-size: '0' is not a positive integer"),
    (["--lr", "nan"], "--lr: 'nan' is not a positive number"),
    (["--model", "lstm", "--set", "foo=1"], "takes no argument foo"),
    (["--model", "lstm", "--set", "window=5"], "comes from --window"),
    (["--set", "cells=[8]"], "give --model MODEL with it"),
    (["--window", "20"], "--window does not apply to the default recipe"),
    (["--lr", "0.01", "--patience", "2"],
     "--lr, --patience: gradient training's option(s); the default recipe is fitted"),
    (["--model", "lstm", "--set", "cells=\"abc\""], "cannot be built"),
])
def test_bad_values_are_refused_before_any_work(data: Path, tmp_path: Path, argv: list[str],
                                                says: str, capsys) -> None:
    out = tmp_path / "run"
    try:
        rc = main(["--data", str(data), "--out", str(out), *argv])
    except SystemExit as exc:  # argparse's own refusal of a value
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert says in err[-1] and err[-1].startswith("host.train: error: ")
    assert not out.exists()


def test_the_default_recipe_takes_the_input_options(tmp_path: Path) -> None:
    for name, seed in (("a", 1), ("b", 2)):  # long enough for its 48 s window
        write_synthetic_session(tmp_path / "d" / name, n_ticks=1200, seed=seed)
    out = tmp_path / "run"
    assert main(["--data", str(tmp_path / "d"), "--out", str(out), "--no-plots",
                 "--protocol", "loso", "--running-centre", "--zero-references"]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["recipe"] and config["running_centre"] and config["zero_references"]
    assert config["reference_settle_s"] == 0  # centring in place of the references' level


def test_sessions_loaded_and_skipped_are_named(data: Path, tmp_path: Path, capsys) -> None:
    root = tmp_path / "d"
    write_synthetic_session(root / "good", n_ticks=300)
    short = write_synthetic_session(root / "short", n_ticks=10)
    nocam = write_synthetic_session(root / "nocam", n_ticks=300)
    lines = (nocam / "ticks.csv").read_text().splitlines()
    header = lines[0].split(",")
    col = header.index("distance_m")
    rows = [line.split(",") for line in lines[1:]]
    for r in rows:
        r[col] = ""
    (nocam / "ticks.csv").write_text("\n".join([lines[0]] + [",".join(r) for r in rows])
                                     + "\n")
    assert main(["--data", str(root), "--model", "fcn", "--protocol", "paper",
                 "--iterations", "1", "--no-plots", "--out", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    assert "loaded good: 300 ticks of 0.12 s" in err
    assert "skipped short: 10 ticks, fewer than one window of 20" in err
    assert "skipped nocam: no camera distance on any tick" in err
    assert short.name in err


def test_mixed_tick_intervals_are_refused_unless_asked(tmp_path: Path, capsys) -> None:
    root = tmp_path / "mixed"
    write_synthetic_session(root / "fast", n_ticks=300, tick_s=0.05)
    write_synthetic_session(root / "slow", n_ticks=300, tick_s=0.12)
    base = ["--data", str(root), "--model", "fcn", "--protocol", "paper", "--iterations", "1",
            "--no-plots"]
    assert main([*base, "--out", str(tmp_path / "r1")]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "different tick intervals (0.05 s, 0.12 s)" in err and "--mix-tick-intervals" in err
    assert main([*base, "--out", str(tmp_path / "r2"), "--mix-tick-intervals"]) == 0
    # the authors' 0.12 s recordings measure 0.120 and 0.122 s: one kind
    near = tmp_path / "near"
    write_synthetic_session(near / "a", n_ticks=300, tick_s=0.12)
    write_synthetic_session(near / "b", n_ticks=300, tick_s=0.122)
    assert main([*base[:1], str(near), *base[2:], "--out", str(tmp_path / "r3")]) == 0


def _cfg(**kw) -> TrainConfig:  # noqa: ANN003
    # 8 evaluation points per fold, as few iterations as that allows: what is checked is
    # that the resumed run is the same bits, not how well it trains
    return TrainConfig(model="fcn", protocol="blocked", iterations=160, batch_size=32,
                       eval_every=20, threads=1, n_folds=2, **kw)


def test_an_interrupted_and_resumed_run_equals_an_uninterrupted_one(data: Path) -> None:
    _, windows = load_windows(data, _cfg())
    torch.manual_seed(0)
    straight = run_protocol(windows, _cfg(), progress=False)
    torch.manual_seed(0)
    # Ctrl-C arrives (as SIGINT, to this process's main thread) during the second fold
    import host.learning.training as training

    real = training.eval_point
    calls = {"n": 0}

    def eval_point(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        calls["n"] += 1
        if calls["n"] == 11:  # fold 1, iteration 60 (8 evaluation points per fold)
            os.kill(os.getpid(), signal.SIGINT)
        return real(*args, **kwargs)

    training.eval_point = eval_point
    try:
        with pytest.raises(TrainingInterrupted) as info:
            run_protocol(windows, _cfg(), progress=False, catch_interrupt=True)
    finally:
        training.eval_point = real
    stopped = info.value
    assert len(stopped.folds) == 1 and stopped.state["iteration"] == 60
    resumed = run_protocol(windows, _cfg(), progress=False, resume=stopped.resume_state())
    for a, b in zip(straight.folds, resumed.folds, strict=True):
        for k, v in a.model.state_dict().items():
            assert torch.equal(v, b.model.state_dict()[k]), k
        np.testing.assert_array_equal(a.y_pred_m, b.y_pred_m)
        assert a.curve == b.curve


def test_ctrl_c_in_the_tool_saves_a_resumable_run(data: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "host.train", "--data", str(data), "--model", "fcn",
            "--protocol", "blocked", "--folds", "2", "--iterations", "3000",
            "--batch-size", "32", "--threads", "1", "--no-plots", "--out", str(out)]
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    seen = ""
    while time.monotonic() < deadline and "loaded b" not in seen:
        seen += proc.stderr.readline()
    time.sleep(0.5)  # into the first fold's iterations
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert (out / RESUME_FILE).is_file() and "--resume" in err and "Traceback" not in err
    state = torch.load(out / RESUME_FILE, weights_only=True)
    assert state["current"]["iteration"] >= 1 and not (out / "checkpoint.json").exists()
    same = argv[3:-2] + ["--out", str(out)]
    # without --resume the directory is not trained over; --resume with other settings
    # is refused
    assert main(same) == 2
    assert main([*same, "--resume", "--seed", "3"]) == 2
    # the same command with --resume finishes the run and clears the saved state
    assert main([*same, "--resume"]) == 0
    assert (out / "checkpoint.json").is_file() and not (out / RESUME_FILE).exists()


def test_when_no_session_gives_a_window_each_says_why(tmp_path: Path, capsys) -> None:
    d = write_synthetic_session(tmp_path / "empty", n_ticks=300)
    header = (d / "ticks.csv").read_text().splitlines()[0]
    (d / "ticks.csv").write_text(header + "\n")  # header only
    assert main(["--data", str(d), "--model", "lstm", "--iterations", "1",
                 "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "skipped empty: 0 ticks, fewer than one window of 20" in err[-2]
    assert err[-1].startswith("host.train: error: no complete windows")
