"""The default recipe end to end: host.train with no --model, export with the tracker's
calibration in the metadata, the live estimator's filtered estimate with its interval,
and host.evaluate's `default` rows with coverage and ECE beside the constant."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from support.sessions import write_synthetic_session

from export.__main__ import export
from host.evaluate.__main__ import main as evaluate_main
from host.learning.calibration import LOOSENESS_GRID
from host.runtime.estimator import STATUS_DEGRADED, STATUS_NONE, STATUS_OK, LiveEstimator
from host.runtime.onnx_model import load_model
from host.train.__main__ import main as train_main

pytestmark = pytest.mark.slow  # trains the default recipe


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("default-data")
    write_synthetic_session(root / "day0", n_ticks=5000, seed=0)
    return root


@pytest.fixture(scope="module")
def default_model(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("default-run")
    run = base / "run"
    assert train_main(["--data", str(data_dir), "--no-plots", "--threads", "1",
                       "--out", str(run)]) == 0
    out = base / "default.onnx"
    export(run, out, data_dir)
    return out


def test_default_recipe_ships_its_calibration_and_reference_level(default_model: Path) -> None:
    model = load_model(default_model, threads=1)
    meta = model.meta
    assert meta.model_name == "blend" and meta.protocol == "blocked"
    assert meta.window == 400  # 48 s of 0.12 s ticks
    t = meta.tracking
    assert t["tracked"] and t["interval"] == 0.8 and t["temperature"] >= 1
    assert t["max_speed_mps"] > 0 and t["output_spread_m"] >= 0
    assert t["diffusion_m2ps"] > 0  # the random-walk prior, measured on the training track
    assert meta.model_input.reference_settle_s == 60.0
    cov = meta.metrics["interval_coverage"]
    assert 0 <= cov["lo"] <= cov["value"] <= cov["hi"] <= 1
    assert "constant_baseline" in meta.metrics


def test_default_recipe_keeps_the_blend_weight_chosen_on_held_out_folds(
        default_model: Path) -> None:
    ckpt = json.loads((default_model.parent / "run" / "checkpoint.json").read_text())
    weight = ckpt["model_kwargs"]["ridge_weight"]
    assert weight in (0.0, 0.25, 0.5, 0.75, 1.0)
    meta = load_model(default_model, threads=1).meta
    assert meta.tracking.get("blend_ridge_weight", weight) == weight


def test_live_estimate_is_filtered_and_stated_with_its_interval(default_model: Path) -> None:
    model = load_model(default_model, threads=1)
    est = LiveEstimator(model, target_ids=[0])
    assert est.calibrated and "calibrated on held-out folds" in est.describe_tracking()
    rng = np.random.default_rng(0)
    tick = model.meta.tick_s
    results = []
    for k in range(600):  # 72 s: past the 60 s the level is taken over
        t = k * tick
        est.add(t, 0, float(-46 + rng.normal(0, 1)), is_target=True)
        for ref in (1, 2, 3, 4):
            est.add(t, ref, float(-60 + rng.normal(0, 1)))
        results.append(est.tick(t + tick / 2))
    assert results[0].status[0] == STATUS_NONE  # filling the window (one row of 400)
    last = results[-1]
    d, lo, hi = last.distance_m[0], last.interval_lo_m[0], last.interval_hi_m[0]
    assert lo <= d <= hi and hi > lo
    assert np.isfinite(last.raw_distance_m[0]) and 0 < last.confidence[0] <= 1
    # The references' level was taken over the first 60 s, then frozen.
    assert abs(est.model_input.level_ticks - 60 / tick) <= 1


def test_first_estimate_within_two_seconds_marked_warming_up(default_model: Path) -> None:
    """Not 48 s of "filling the window": an estimate from what the window holds once
    WARM_UP_S of it holds every node, degraded with its reason, its interval wider than
    once the window is full."""
    model = load_model(default_model, threads=1)
    est = LiveEstimator(model, target_ids=[0])
    tick = model.meta.tick_s
    rng = np.random.default_rng(1)
    first, widths = None, {}
    for k in range(int(60 / tick)):
        t = k * tick  # the first readings at t = 0
        est.add(t, 0, float(-50 + rng.normal(0, 1)), is_target=True)
        for ref in (1, 2, 3, 4):
            est.add(t, ref, float(-60 + rng.normal(0, 1)))
        r = est.tick(t + tick / 2)
        if r.status[0] != STATUS_NONE:
            first = r.t_s if first is None else first
            widths[k] = float(r.interval_hi_m[0] - r.interval_lo_m[0])
            if k * tick < 47:  # the window (400 ticks, 48 s) not full yet
                assert r.status[0] == STATUS_DEGRADED and r.reasons[0].startswith(
                    "warming up: the window holds "), r.reasons
            assert r.interval_lo_m[0] <= r.distance_m[0] <= r.interval_hi_m[0]
        else:
            assert "filling the window" in r.reasons[0]
    assert first is not None and first <= 2.0, first
    assert r.status[0] == STATUS_OK and 0 not in r.reasons  # full: no longer warming up
    ks = sorted(widths)
    assert widths[ks[0]] > widths[ks[-1]]  # the first interval is the wider


def test_uncalibrated_models_are_tracked_and_say_so(default_model: Path) -> None:
    model = load_model(default_model, threads=1)
    model.meta.tracking = {}
    est = LiveEstimator(model, target_ids=[0])
    assert not est.calibrated and "UNCALIBRATED" in est.describe_tracking()
    assert est.settings.temperature == 1.0
    raw = LiveEstimator(model, target_ids=[0], track=False)
    assert raw.tracker is None


def test_evaluate_default_rows_carry_coverage_and_ece(data_dir: Path, tmp_path: Path) -> None:
    js, out = tmp_path / "rows.json", tmp_path / "report.md"
    assert evaluate_main(["--data", str(data_dir), "--protocols", "blocked", "--models",
                          "default", "--baselines", "constant", "--threads", "1", "--quiet",
                          "--json", str(js), "--out", str(out)]) == 0
    rows = json.loads(js.read_text())
    row = next(r for r in rows if r["model"] == "default")
    m = row["metrics"]
    assert m["interval"] == 0.8
    for key in ("interval_coverage", "ece"):
        assert m[key]["lo"] <= m[key]["value"] <= m[key]["hi"]
    assert row["recipe"]["track"] and "metrics_untracked" in row
    assert any(r["model"] == "constant" and r["window"] == row["window"] for r in rows)
    line = next(x for x in out.read_text().splitlines() if "| default |" in x)
    assert "of 80%" in line


def test_target_offset_adaptation_finds_the_new_sessions_db_offset(tmp_path: Path) -> None:
    from dataclasses import replace as dc_replace

    from host.learning.config import TrainConfig
    from host.learning.dataset import load_sessions, make_windows, prepare_session
    from host.learning.protocol import run_protocol

    for k in range(2):
        write_synthetic_session(tmp_path / f"day{k}", n_ticks=3000, seed=k)
    a, b = (prepare_session(s) for s in load_sessions(tmp_path))
    shifted = b.rssi_dbm.copy()
    shifted[:, 0] += 6.0  # the new day's target reads 6 dB hot
    windows = make_windows([a, dc_replace(b, rssi_dbm=shifted)], 20)
    cfg = TrainConfig(model="ctxridge", model_kwargs={"contexts": [1, 20]}, window=20,
                      protocol="loso", adapt_s=60.0, adapt_method="target-offset",
                      iterations=0, threads=1)
    result = run_protocol(windows, cfg, progress=False)
    held_out_b = next(f for f in result.folds if "day1" in f.split.description)
    assert held_out_b.offset_m == pytest.approx(-6.0, abs=1.0)  # dB, on the target column
    test = held_out_b.split.test
    adapted = np.mean(np.abs(held_out_b.raw_pred_m - windows.y_m[test]))
    plain = run_protocol(windows, dc_replace(cfg, adapt_s=0.0), progress=False)
    unadapted_fold = next(f for f in plain.folds if "day1" in f.split.description)
    unadapted = np.mean(np.abs(unadapted_fold.raw_pred_m[-len(test):] - windows.y_m[test]))
    assert adapted < 0.5 * unadapted


def test_target_offset_is_used_only_where_it_helped_inside_the_training_sessions(
        tmp_path: Path) -> None:
    from dataclasses import replace as dc_replace

    from host.learning.adaptation import target_offset_check
    from host.learning.config import TrainConfig
    from host.learning.dataset import load_sessions, make_windows, prepare_session

    for k in range(3):
        write_synthetic_session(tmp_path / f"day{k}", n_ticks=2500, seed=k)
    days = [prepare_session(s) for s in load_sessions(tmp_path)]
    cfg = TrainConfig(model="ctxridge", model_kwargs={"contexts": [1, 20]}, window=20,
                      protocol="loso", adapt_s=60.0, adapt_method="target-offset",
                      iterations=0, threads=1)

    def check(offsets_db: list[float]) -> dict:
        moved = []
        for d, off in zip(days, offsets_db, strict=True):
            x = d.rssi_dbm.copy()
            x[:, 0] += off
            moved.append(dc_replace(d, rssi_dbm=x))
        w = make_windows(moved, 20)
        return target_offset_check(w, np.flatnonzero(w.session != 2), cfg)

    differ = check([0.0, 8.0, 0.0])  # the training days' targets read 8 dB apart
    assert differ["use"] and len(differ["inner_mae_cm_with_offset"]) == 2
    assert sum(differ["inner_mae_cm_with_offset"]) < sum(differ["inner_mae_cm_without"])
    one = target_offset_check(make_windows(days[:2], 20), np.flatnonzero(
        make_windows(days[:2], 20).session == 0), cfg)
    assert one["use"] and "unchecked" in one["why"]  # one training session: nothing to ask


def test_the_composing_walk_goes_from_training_to_the_live_filter(tmp_path: Path) -> None:
    # host.train --motion-prior composing-walk: the looseness chosen on held-out folds is
    # stored beside the measured q, and the live filter runs the walk it says. Half the
    # module's session: the plumbing is under test, not the fit (2 s against 21 s).
    data_dir = tmp_path / "data"
    write_synthetic_session(data_dir / "day0", n_ticks=2500, seed=0)
    run = tmp_path / "run"
    assert train_main(["--data", str(data_dir), "--no-plots", "--threads", "1",
                       "--motion-prior", "composing-walk", "--out", str(run)]) == 0
    out = tmp_path / "walk.onnx"
    export(run, out, data_dir)
    model = load_model(out, threads=1)
    t = model.meta.tracking
    assert "diffusion_m2ps" not in t and t["walk_measured_m2ps"] > 0
    assert t["walk_looseness"] in LOOSENESS_GRID
    assert t["walk_m2ps"] == pytest.approx(t["walk_measured_m2ps"] * t["walk_looseness"])
    folds = json.loads((run / "metrics.json").read_text())["folds"]
    assert all(f["walk_looseness"] in LOOSENESS_GRID for f in folds)  # per fold, cross-fitted
    est = LiveEstimator(model, target_ids=[0])
    assert est.settings.walk_m2ps == t["walk_m2ps"]
    assert est.settings.jump_rate_ps == t["walk_jump_rate_ps"]
    assert f"composing random-walk prior q = {t['walk_m2ps']:.2g}" in est.describe_tracking()
