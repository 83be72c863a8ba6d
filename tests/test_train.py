"""host.train end to end on a tiny session: run directory, checkpoint contract, determinism."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from support.sessions import write_synthetic_session

from host.learning.checkpoint import CHECKPOINT_FILE, WEIGHTS_FILE, load_checkpoint
from host.learning.dataset import load_sessions, make_windows, prepare_session
from host.train.__main__ import main, summary_line

pytestmark = pytest.mark.slow  # trains models

REPO = Path(__file__).resolve().parents[1]

CHECKPOINT_KEYS = {"model_name", "model_kwargs", "state_dict", "norm_mean", "norm_std",
                   "bin_edges", "window", "node_ids", "node_roles", "tick_s",
                   "data_fingerprint", "protocol", "metrics"}


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_session(tmp_path_factory.mktemp("data") / "day1", n_ticks=500)


def _train(session_dir: Path, out: Path, model: str, protocol: str = "paper",
           extra: tuple[str, ...] = ()) -> None:
    argv = ["--data", str(session_dir), "--model", model, "--protocol", protocol,
            "--iterations", "4", "--batch-size", "64", "--eval-every", "2", "--threads", "1",
            "--out", str(out), *extra]
    assert main(argv) == 0


@pytest.mark.parametrize("model", ["lstm", "cnn", "fcn"])
def test_paper_models_train_and_write_the_run_directory(session_dir: Path, tmp_path: Path,
                                                        model: str) -> None:
    out = tmp_path / model
    _train(session_dir, out, model, extra=("--no-plots",) if model != "lstm" else ())
    _, ckpt = load_checkpoint(out)
    assert (out / CHECKPOINT_FILE).is_file() and (out / WEIGHTS_FILE).is_file()
    assert not (out / "checkpoint.pt").exists()
    assert CHECKPOINT_KEYS <= set(ckpt)
    assert ckpt["model_name"] == model and ckpt["protocol"] == "paper"
    assert len(ckpt["bin_edges"]) == 31 and ckpt["window"] == 20
    assert ckpt["node_ids"] == [0, 1, 2, 3, 4] and ckpt["node_roles"][0] == "target"
    assert len(ckpt["norm_mean"]) == 5 and min(ckpt["norm_std"]) > 0
    assert ckpt["norm_mean"][0] < 0  # dBm
    config = json.loads((out / "config.json").read_text())
    assert config["iterations"] == 4 and config["lr"] == 1e-4 and config["clip_norm"] == 10.0
    metrics = json.loads((out / "metrics.json").read_text())
    curve = metrics["folds"][0]["curve"]
    assert [c["iteration"] for c in curve] == [2, 4]
    assert 0.0 <= metrics["overall"]["bin_accuracy"]["value"] <= 1.0
    if model == "lstm":
        for png in ("curves.png", "error_cdf.png", "trace.png"):
            assert (out / png).stat().st_size > 1000


def test_load_checkpoint_reproduces_the_run(session_dir: Path, tmp_path: Path) -> None:
    _train(session_dir, tmp_path / "a", "lstm", extra=("--no-plots",))
    model, ckpt = load_checkpoint(tmp_path / "a")
    assert not model.training
    series = prepare_session(load_sessions(session_dir)[0])
    ws = make_windows([series], ckpt["window"])
    x = ((ws.x_dbm - np.array(ckpt["norm_mean"])) / np.array(ckpt["norm_std"]))
    with torch.no_grad():
        logits = model(torch.from_numpy(x.astype(np.float32)))
    assert logits.shape == (len(ws), 30)
    # same seed, same data: the same weights, byte for byte
    _train(session_dir, tmp_path / "b", "lstm", extra=("--no-plots",))
    _, again = load_checkpoint(tmp_path / "b")
    for k, v in ckpt["state_dict"].items():
        assert torch.equal(v, again["state_dict"][k]), k
    assert again["data_fingerprint"] == ckpt["data_fingerprint"]


def test_blocked_trains_a_model_per_fold(session_dir: Path, tmp_path: Path) -> None:
    _train(session_dir, tmp_path / "blk", "fcn", "blocked", extra=("--no-plots",))
    metrics = json.loads((tmp_path / "blk" / "metrics.json").read_text())
    assert len(metrics["folds"]) == 5
    assert sum(f["n_test"] for f in metrics["folds"]) == metrics["overall"]["n"]


def test_grouped_loso_with_refit_ships_a_model_trained_on_every_window(tmp_path: Path) -> None:
    data = tmp_path / "data"
    for day in range(2):
        for k in range(2):
            write_synthetic_session(data / f"day{day}_s{k}", n_ticks=150, seed=10 * day + k)
    out = tmp_path / "run"
    _train(data, out, "fcn", "loso", extra=("--no-plots", "--loso-groups", "2", "--refit",
                                             "--lr-schedule", "cosine"))
    metrics = json.loads((out / "metrics.json").read_text())
    assert [f["description"] for f in metrics["folds"]] == [
        "held out day0_s0, day1_s0", "held out day0_s1, day1_s1"]
    assert sum(f["n_test"] for f in metrics["folds"]) == metrics["overall"]["n"]
    _, ckpt = load_checkpoint(out)
    windows = make_windows([prepare_session(s) for s in load_sessions(data)], 20)
    flat = windows.x_dbm.reshape(-1, 5).astype(np.float64)
    np.testing.assert_allclose(ckpt["norm_mean"], flat.mean(axis=0))  # all windows, not a fold
    assert ckpt["fold"].startswith(f"refit on all {len(windows)} windows")
    config = json.loads((out / "config.json").read_text())
    assert config["refit"] is True and config["lr_schedule"] == "cosine"


def test_the_shipped_recipe_file_loads_into_a_valid_train_config() -> None:
    from host.release.recipe import load_recipe

    recipe = load_recipe(REPO / "models" / "recipes" / "shipped.json")
    cfg = recipe.train
    assert (cfg.model, cfg.protocol, cfg.loso_groups, cfg.refit) == ("lstm", "loso", 4, True)
    assert cfg.model_kwargs == {"cells": [32, 64]} and cfg.window == 20 and cfg.threads == 1
    sessions = recipe.train_sessions.sessions()
    assert len(sessions) == 44 and sessions[0].name == "day0_s0" and sessions[0].seed == 100
    assert {s.minutes for s in sessions} == {30.0}
    assert [s.seed for s in recipe.held_out.sessions()] == [403, 412, 413, 414, 415]


@pytest.mark.parametrize(("change", "message"), [
    (lambda r: r["train"].update(lr_schedul="cosine"), r"unknown training setting\(s\) lr_schedul"),
    (lambda r: r["train"].update(iterations="900"), r"iterations='900' is not of type int"),
    (lambda r: r["train"].update(protocol="random"), r"unknown protocol 'random'"),
    (lambda r: r["held_out"].pop("minutes"), r'"held_out": missing minutes'),
    (lambda r: r["train_sessions"].update(days=[]), r"train_sessions.days"),
    (lambda r: r.update(extra=1), r"unknown key\(s\) extra"),
])
def test_a_bad_recipe_is_an_error_naming_the_file(tmp_path: Path, change, message: str) -> None:
    from host.core.errors import InputError
    from host.release.recipe import load_recipe

    recipe = json.loads((REPO / "models" / "recipes" / "shipped.json").read_text())
    change(recipe)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(recipe))
    with pytest.raises(InputError, match=message) as caught:
        load_recipe(path)
    assert str(caught.value).startswith(f"{path}: ")


def test_context_ridge_is_fitted_in_closed_form(session_dir: Path, tmp_path: Path) -> None:
    _train(session_dir, tmp_path / "ctx", "ctxridge", "blocked",
           extra=("--no-plots", "--window", "40", "--set", "contexts=[1,10,40]",
                  "--set", "spreads=[10]"))
    model, ckpt = load_checkpoint(tmp_path / "ctx")
    assert ckpt["window"] == 40
    metrics = json.loads((tmp_path / "ctx" / "metrics.json").read_text())
    assert all(f["selected"]["contexts"] for f in metrics["folds"])
    # the synthetic target RSSI follows the distance: well below the constant mean's
    # error (a 0.9 m sine around 2 m: about 2/pi * 90 = 57 cm)
    assert metrics["overall"]["mae_cm"]["value"] < 40


def test_bad_data_is_a_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["--data", str(tmp_path / "nope"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("host.train: error:") and "\n" not in err
    assert not (tmp_path / "r").exists()


def test_simulated_session_is_valid_data(tmp_path: Path) -> None:
    sim = tmp_path / "sim"
    done = subprocess.run([sys.executable, "-m", "host.sim", "session", "--out", str(sim),
                           "--minutes", "1", "--seed", "1"], capture_output=True, text=True)
    if done.returncode != 0 and "No module named host.sim" in done.stderr:
        pytest.skip("host.sim not available")
    assert done.returncode == 0, done.stderr
    _train(sim, tmp_path / "run", "fcn", extra=("--no-plots",))
    _, ckpt = load_checkpoint(tmp_path / "run")
    assert ckpt["tick_s"] == pytest.approx(0.05)
    assert ckpt["node_ids"][0] == 0


def test_the_summary_line_leaves_out_an_ece_that_was_not_measured() -> None:
    # Coverage stated but some window's confidence not finite: the report has no ECE,
    # and the one line says the rest (it used to raise TypeError after training).
    figure = {"value": 0.5, "lo": 0.4, "hi": 0.6}
    scores = {"bin_accuracy": figure, "e_cm": figure, "mae_cm": figure, "interval": 0.8,
              "interval_coverage": {"value": 0.79, "lo": 0.7, "hi": 0.85}, "ece": None}
    constant = {"bin_accuracy": figure, "e_cm": figure, "mae_cm": figure}
    line = summary_line("default", "blocked", scores, constant)
    assert "80% interval covers 79.0%" in line and "ECE" not in line
    with_ece = summary_line("default", "blocked", {**scores, "ece": figure}, constant)
    assert with_ece.endswith("ECE 0.500")
