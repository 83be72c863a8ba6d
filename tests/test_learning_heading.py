"""The robot's heading in training (host.learning.heading): the camera's heading at each
tick, the target corrected with the camera's labels where a fold trains on a session and
label-free where it tests on it, sessions without heading as before, and the model's
metadata saying which."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support.sessions import write_synthetic_session

from host.core.camera_file import CameraSample, write_camera
from host.core.errors import InputError
from host.core.session import CAMERA_FILE, TICKS_FILE, load_session, read_ticks, write_ticks
from host.estimation.heading_term import label_free_corrected
from host.learning.config import TrainConfig
from host.learning.dataset import load_sessions, make_windows, prepare_session
from host.learning.heading import session_headings, tick_headings
from host.learning.preparation import load_series, model_series
from host.learning.splits import make_splits
from host.link.heading_input import camera_headings

TICK_S = 0.12


def _pattern_db(heading_deg: np.ndarray, phase_deg: float) -> np.ndarray:
    return 4.0 * np.cos(np.radians(heading_deg - phase_deg)) \
        + 1.5 * np.sin(2 * np.radians(heading_deg))


def write_heading_session(directory: Path, seed: int, phase_deg: float,
                          n_ticks: int = 1200) -> Path:
    """A synthetic session whose target reads a heading term g(θ) the camera's heading
    gives (the robot turning slowly round, at a rate of its own), camera.csv at the ticks."""
    write_synthetic_session(directory, n_ticks=n_ticks, seed=seed, tick_s=TICK_S)
    table = read_ticks(directory / TICKS_FILE)
    heading = np.mod(360.0 * table.t_s / (13.0 + 4 * seed) + 11.0 * seed, 360.0)
    rssi = table.rssi_dbm.copy()
    rssi[:, 0] = np.round(rssi[:, 0] + _pattern_db(heading, phase_deg), 2)
    write_ticks(directory / TICKS_FILE, replace(table, rssi_dbm=rssi.astype(np.float32)))
    write_camera(directory / CAMERA_FILE, [
        CameraSample(float(t), 0.0, 0.0, 1.0, float(h), 7, "marker")
        for t, h in zip(table.t_s, heading, strict=True)])
    return directory


@pytest.fixture(scope="module")
def heading_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    data = tmp_path_factory.mktemp("heading")
    for k, phase in enumerate((30.0, 150.0, 260.0)):
        write_heading_session(data / f"s{k}", seed=k + 1, phase_deg=phase)
    return data


def test_a_tick_takes_the_newest_trusted_heading_at_or_before_it_within_the_limit() -> None:
    camera = [CameraSample(0.00, 0, 0, 1.0, 10.0, 7, "marker"),
              CameraSample(0.50, 0, 0, 0.0, 20.0, 7, "marker"),  # untrusted: skipped
              CameraSample(1.00, 0, 0, 1.0, math.nan, None, "none"),  # no heading: skipped
              CameraSample(1.20, 0, 0, 0.9, 370.0, None, "motion"),  # any source; mod 360
              CameraSample(5.00, 0, 0, 1.0, 200.0, None, "imported")]
    ticks = np.array([-0.1, 0.0, 0.6, 1.0, 1.1, 1.2, 2.2, 2.21, 4.99, 5.0, 9.0])
    got = tick_headings(camera, ticks, max_age_s=1.0)
    want = [np.nan, 10.0, 10.0, 10.0, np.nan, 10.0, 10.0, np.nan, np.nan, 200.0, np.nan]
    np.testing.assert_array_equal(got, want)
    # the live path's camera source (host.infer --heading-from camera) agrees tick by tick
    timeline = camera_headings(camera, target=0, max_age_s=1.0)
    live = [timeline.latest(0, float(t)).heading_deg for t in ticks]
    np.testing.assert_array_equal(got, [np.nan if h is None else h for h in live])


def test_a_session_without_camera_heading_trains_exactly_as_before(tmp_path: Path) -> None:
    plain = write_synthetic_session(tmp_path / "plain", n_ticks=300)
    old = write_heading_session(tmp_path / "old", seed=1, phase_deg=0.0, n_ticks=300)
    rows = (old / CAMERA_FILE).read_text().splitlines()  # camera.csv from before the heading
    (old / CAMERA_FILE).write_text("\n".join(",".join(r.split(",")[:4]) for r in rows) + "\n")
    for directory in (plain, old):
        assert session_headings(load_session(directory)) is None
        series = load_series(directory, TrainConfig())
        raw = make_windows(series, 20)
        auto = make_windows(model_series(series, TrainConfig(use_heading="auto")), 20)
        assert not auto.heading_corrected and auto.x_label_free_dbm is None
        assert auto.x_dbm.tobytes() == raw.x_dbm.tobytes()
        with pytest.raises(InputError, match=f"no camera heading.*{directory.name}"):
            model_series(series, TrainConfig(use_heading="on"))


def test_one_session_without_heading_turns_auto_off(heading_data: Path, tmp_path: Path) -> None:
    shutil.copytree(heading_data, tmp_path / "data")
    write_synthetic_session(tmp_path / "data" / "z", n_ticks=300)
    series = load_series(tmp_path / "data", TrainConfig())
    assert [s.heading_deg is not None for s in series] == [True, True, True, False]
    assert all(s.pattern is None for s in model_series(series, TrainConfig()))


def test_training_corrects_with_the_labels_and_a_held_out_session_label_free(
        heading_data: Path) -> None:
    cfg = TrainConfig(use_heading="auto", protocol="loso")
    raw = load_series(heading_data, cfg)
    series = model_series(raw, cfg)
    for phase, before, after in zip((30.0, 150.0, 260.0), raw, series, strict=True):
        assert before.heading_deg is not None and after.pattern is not None
        true = _pattern_db(before.heading_deg, phase)
        fitted = after.pattern.pattern.gain_db(before.heading_deg)
        assert np.max(np.abs(fitted - true)) < 0.5  # the camera's labels pin it down
        assert abs(after.pattern.exponent - 2.0) < 0.2  # the path-loss law fitted with it
        np.testing.assert_allclose(after.rssi_dbm[:, 0], before.rssi_dbm[:, 0] - fitted,
                                   atol=1e-4)
        # label-free: the live steps from a flat start, blind to the camera's distance
        assert after.label_free_dbm is not None
        assert after.label_free_dbm[:, 0].tobytes() == label_free_corrected(
            before.heard_t_s, before.heading_deg, before.rssi_dbm[:, 0]).tobytes()
        moved = model_series([replace(before, distance_m=before.distance_m * 1.7 + 0.3)],
                             cfg)[0]
        assert moved.label_free_dbm[:, 0].tobytes() == after.label_free_dbm[:, 0].tobytes()
        assert not np.array_equal(moved.rssi_dbm[:, 0], after.rssi_dbm[:, 0])
        assert np.array_equal(after.rssi_dbm[:, 1:], before.rssi_dbm[:, 1:], equal_nan=True)

    windows = make_windows(series, 20)
    assert windows.heading_corrected
    for split in make_splits(windows, "loso"):
        tested = split.tested_sessions(windows)
        assert len(tested) == 1
        train, test = windows.subset(split.train, tested), windows.subset(split.test, tested)
        assert train.x_dbm.tobytes() == windows.x_dbm[split.train].tobytes()
        assert test.x_dbm.tobytes() == windows.x_label_free_dbm[split.test].tobytes()
    # blocked tests on every session: each of its folds reads every window label-free
    for split in make_splits(windows, "blocked"):
        train = windows.subset(split.train, split.tested_sessions(windows))
        assert train.x_dbm.tobytes() == windows.x_label_free_dbm[split.train].tobytes()


@pytest.mark.slow  # trains and exports two small models
def test_the_model_metadata_says_its_input_is_heading_corrected(heading_data: Path,
                                                                 tmp_path: Path) -> None:
    from export.__main__ import export
    from host.runtime.onnx_model import ModelError, ModelMetadata, load_model
    from host.train.__main__ import main

    out = tmp_path / "run"
    assert main(["--data", str(heading_data), "--model", "fcn", "--protocol", "loso",
                 "--iterations", "4", "--batch-size", "64", "--threads", "1", "--refit",
                 "--no-plots", "--out", str(out)]) == 0
    ckpt = json.loads((out / "checkpoint.json").read_text())
    assert ckpt["heading_corrected"] is True
    heading = json.loads((out / "metrics.json").read_text())["heading"]
    assert heading["used"] and heading["setting"] == "auto"
    assert sorted(heading["patterns"]) == ["s0", "s1", "s2"]
    assert json.loads((out / "config.json").read_text())["use_heading"] == "auto"
    export(out, tmp_path / "m.onnx", heading_data)
    meta = load_model(tmp_path / "m.onnx").meta
    assert meta.heading_corrected is True
    assert ModelMetadata.from_props(meta.to_props()).heading_corrected is True
    bad = {**meta.to_props(), "heading_corrected": '"yes"'}
    with pytest.raises(ModelError, match="heading_corrected"):
        ModelMetadata.from_props(bad).validate()
    # offline, the replay gives such a model the sessions' camera heading, label-free
    from host.evaluate.sim_to_real import evaluate_onnx
    assert [r["heading"] for r in evaluate_onnx(tmp_path / "m.onnx", heading_data,
                                                n_boot=10)] == ["camera"] * 3

    off = tmp_path / "off"
    assert main(["--data", str(heading_data), "--model", "fcn", "--protocol", "loso",
                 "--iterations", "4", "--batch-size", "64", "--threads", "1",
                 "--heading", "off", "--no-plots", "--out", str(off)]) == 0
    assert json.loads((off / "checkpoint.json").read_text())["heading_corrected"] is False
    assert [prepare_session(s).heading_deg is not None
            for s in load_sessions(heading_data)] == [True] * 3


def test_heading_off_does_not_read_camera_csv(heading_data: Path, tmp_path: Path) -> None:
    from host.core.errors import SessionError

    broken = shutil.copytree(heading_data / "s0", tmp_path / "s0")
    (broken / CAMERA_FILE).write_text((broken / CAMERA_FILE).read_text()
                                      .replace("marker", "compass", 1))
    with pytest.raises(SessionError, match=CAMERA_FILE):
        load_series(broken, TrainConfig())
    (series,) = load_series(broken, TrainConfig(use_heading="off"))
    assert series.heading_deg is None


def test_a_held_out_session_weighs_the_path_loss_law_of_its_label_free_reading(
        heading_data: Path) -> None:
    """With the heading used and the filter on, each loso fold's held-out session also
    weighs the path-loss law of its label-free corrected reading (as host.infer does),
    on the same network evidence and the same calibration choices; off, as before."""
    from host.learning.config import default_config
    from host.learning.protocol import run_protocol

    raw = load_series(heading_data, TrainConfig())
    results = {}
    for law in (True, False):
        cfg = replace(default_config(TICK_S, protocol="loso", heading_law=law), threads=1)
        series = model_series(raw, cfg)
        windows = make_windows(series, cfg.window)
        results[law] = run_protocol(windows, cfg, progress=False)
    # the law reads the label-free reading in dBm at each window's end, NaN without heading
    assert windows.target_free_dbm is not None
    for k, s in enumerate(series):
        mine = windows.session == k
        ends = windows.end_tick[mine]
        want = np.where(np.isfinite(s.heading_deg[ends]),
                        label_free_corrected(s.heard_t_s, s.heading_deg,
                                             raw[k].rssi_dbm[:, 0])[ends], np.nan)
        np.testing.assert_array_equal(windows.target_free_dbm[mine], want)
    on, off = results[True], results[False]
    assert on.calibration["held_out_path_loss"] is True
    assert "held_out_path_loss" not in off.calibration
    for a, b in zip(on.folds, off.folds, strict=True):
        np.testing.assert_array_equal(a.probabilities, b.probabilities)
        assert (a.temperature, a.output_spread_m) == (b.temperature, b.output_spread_m)
        assert not np.allclose(a.y_pred_m, b.y_pred_m)  # the law moved the estimate
        assert np.isfinite(a.y_pred_m).all() and (a.lo_m <= a.hi_m).all()


def test_host_train_says_when_the_held_out_sessions_weigh_the_law(heading_data: Path) -> None:
    from host.train.__main__ import heading_line

    series = load_series(heading_data, TrainConfig())
    assert "path-loss law" in heading_line(series, used=True, law=True)
    assert "path-loss law" not in heading_line(series, used=True, law=False)
    assert heading_line(series, used=False, law=True).endswith("camera heading)")


def test_the_default_recipe_reads_running_means_where_the_heading_is_in_force(
        heading_data: Path, tmp_path: Path) -> None:
    """With the heading in force the default recipe reads each link relative to its own
    running mean (the session's own level, not the references'); without, as before."""
    import json

    from host.learning.config import default_config
    from host.train.__main__ import main

    with_heading, without = default_config(TICK_S, heading=True), default_config(TICK_S)
    assert with_heading.running_centre and with_heading.reference_settle_s == 0
    assert not without.running_centre and without.reference_settle_s > 0
    for setting, centred in (("on", True), ("off", False)):
        out = tmp_path / setting
        assert main(["--data", str(heading_data), "--protocol", "loso", "--heading", setting,
                     "--no-plots", "--out", str(out)]) == 0
        config = json.loads((out / "config.json").read_text())
        assert config["running_centre"] is centred
        assert (config["reference_settle_s"] == 0) is centred
