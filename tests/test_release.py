"""The release pipeline (`make model`) end to end on a tiny recipe: simulate, train,
export, score held-out layouts through the real SIL binary and the bundled demo."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from host.release.__main__ import main
from host.runtime.onnx_model import load_model
from host.sim.sil_binary import REPO_SIL

TINY_RECIPE = {
    "description": "a tiny recipe for the test",
    "train_sessions": {"days": [0, 1], "sessions_per_day": 2, "minutes_per_day": 1.0,
                       "seed_base": 100, "seed_per_day": 10},
    "train": {"model": "lstm", "model_kwargs": {"cells": [8, 8], "hidden": [8]},
              "protocol": "loso", "loso_groups": 2, "refit": True, "iterations": 20,
              "batch_size": 64, "lr": 0.003, "eval_every": 10, "seed": 0, "threads": 1},
    "held_out": {"days": [3], "minutes": 0.25, "seed_base": 400, "seed_per_day": 1},
}

pytestmark = [pytest.mark.slow,  # the shipped-model pipeline
              pytest.mark.skipif(not REPO_SIL.is_file(), reason="SIL binary not built (make sil)")]


def test_release_builds_exports_and_scores_every_figure_beside_the_constant(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recipe = tmp_path / "tiny.json"
    recipe.write_text(json.dumps(TINY_RECIPE))
    out, work = tmp_path / "tiny.onnx", tmp_path / "work"
    assert main(["--recipe", str(recipe), "--out", str(out), "--work", str(work)]) == 0
    printed = capsys.readouterr().out
    assert "loso, 2 groups" in printed and "held-out layout 3 via SIL" in printed
    card = json.loads((work / "card.json").read_text())
    assert sorted(p.name for p in (work / "data").iterdir()) == [
        "day0_s0", "day0_s1", "day1_s0", "day1_s1"]
    meta = load_model(out).meta
    assert meta.protocol == "loso" and meta.model_kwargs["cells"] == [8, 8]
    folds = card["loso"]
    assert folds["lstm"]["n"] == folds["constant"]["n"] > 1000  # the same windows
    assert card["recipe"]["train"]["iterations"] == 20
    day3 = card["held_out"]["per_day"]["3"]
    assert card["held_out"]["seeds"] == {"3": 403} and day3["n"] > 200  # 15 s at 20 Hz
    assert day3["constant_m"] == meta.constant_prediction_m and day3["constant_mae_cm"] > 0
    assert card["demo"]["n"] > 1500 and 1 <= card["demo"]["bin_spread"]["distinct_bins"] <= 30
    assert (work / "heldout_day3" / "raw.bin").stat().st_size > 0

    # The model is there now: a second run refuses to replace it without --force.
    assert main(["--recipe", str(recipe), "--out", str(out), "--work", str(work)]) == 2
    assert "exists (use --force to replace it)" in capsys.readouterr().err


def test_a_bad_recipe_exits_2_with_one_line(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    recipe = tmp_path / "bad.json"
    recipe.write_text('{"train": {"model": "lstm",}}')
    assert main(["--recipe", str(recipe), "--out", str(tmp_path / "m.onnx")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"host.release: error: {recipe}:1: not valid JSON") and \
        err.count("\n") == 1
