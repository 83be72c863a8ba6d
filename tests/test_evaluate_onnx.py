"""host.evaluate --onnx: an exported model replayed over recordings at its own tick."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from host.evaluate.__main__ import main
from host.learning.dataset import DistanceBins, make_windows, prepare_session
from host.runtime.held_replay import tick_rows
from host.runtime.onnx_model import load_model
from host.sim.generate import simulate
from host.sim.scenario import load_scenario
from host.sim.session_files import write_sim_session
from host.sim.stats import resample

MODEL = Path(__file__).resolve().parents[1] / "models" / "lstm.onnx"


@pytest.fixture(scope="module")
def sim_result():
    return simulate(load_scenario(), day_index=1, minutes=2.0, seed=21)


def _write_authors_csv(path: Path, result, interval_s: float) -> None:
    """The authors' sorted_data format: distance in cm, RSSI positive (-dBm), rows held."""
    table = resample(result.ticks, interval_s)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["", "distance", "dt", "T", *(f"rssi_{i}" for i in range(5))])
        for k in range(len(table)):
            rssi = table.rssi_dbm[k]
            if not np.isfinite(rssi).all() or not np.isfinite(table.distance_m[k]):
                continue
            w.writerow([k, f"{table.distance_m[k] * 100:.2f}", f"{interval_s}",
                        f"{table.t_s[k]:.3f}", *(str(int(-v)) for v in rssi)])


def test_rows_are_held_until_the_next_one():
    ticks, rows = tick_rows(np.array([0.0, 0.12, 0.24, 1.2]), 0.05)
    assert np.allclose(ticks[:6], [0.0, 0.05, 0.1, 0.15, 0.2, 0.25])
    assert rows[:6].tolist() == [0, 0, 0, 1, 1, 2]
    assert rows[-1] == 3 and (rows[6:-1] == 2).all()  # a gap holds the last row


def test_tick_rate_session_scores_like_the_training_windows(sim_result, tmp_path, capsys):
    """At the model's own tick nothing is held: every figure must equal a direct run of the
    network on the training code's windows of the same session."""
    session_dir = write_sim_session(sim_result, tmp_path / "rec")
    js = tmp_path / "rows.json"
    assert main(["--onnx", str(MODEL), "--data", str(session_dir), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "sim-to-real" in out and "constant MAE cm" in out
    (row,) = json.loads(js.read_text())
    assert row["protocol"] == "sim-to-real" and row["session"] == "sim"  # its meta name

    from host.core.session import load_session

    model = load_model(MODEL)
    windows = make_windows([prepare_session(load_session(session_dir))], model.meta.window)
    estimate = model.predict(windows.x_dbm).distance_m.astype(float)
    truth = windows.y_m
    assert row["n_rows"] == len(truth)
    assert row["mae_cm"]["value"] == pytest.approx(np.mean(np.abs(estimate - truth)) * 100,
                                                   abs=1e-3)
    c = model.meta.constant_prediction_m
    assert row["constant_m"] == c
    assert row["constant_mae_cm"]["value"] == pytest.approx(np.mean(np.abs(c - truth)) * 100,
                                                            abs=1e-3)
    assert row["corr"]["value"] == pytest.approx(np.corrcoef(estimate, truth)[0, 1], abs=1e-6)
    bins = DistanceBins(np.asarray(model.meta.bin_edges_m))
    hit = np.mean(bins.label(estimate) == bins.label(truth))
    assert row["bin_accuracy"]["value"] == pytest.approx(hit)
    for key in ("mae_cm", "constant_mae_cm", "corr", "bin_accuracy"):
        assert np.isfinite([row[key]["lo"], row[key]["hi"]]).all()
        assert row[key]["lo"] <= row[key]["hi"]

    # a rerun replaces its own row in --json rather than adding a second one
    assert main(["--onnx", str(MODEL), "--data", str(session_dir), "--json", str(js)]) == 0
    assert len(json.loads(js.read_text())) == 1


def test_authors_csv_at_their_row_interval_is_replayed_held(sim_result, tmp_path, capsys):
    data = tmp_path / "csvs"
    data.mkdir()
    _write_authors_csv(data / "slow_sorted.csv", sim_result, 0.12)
    js = tmp_path / "rows.json"
    assert main(["--onnx", str(MODEL), "--data", str(data), "--json", str(js)]) == 0
    (row,) = json.loads(js.read_text())
    assert row["session"] == "slow_sorted"
    assert row["row_interval_s"] == pytest.approx(0.12, abs=1e-3)
    # one score per recorded row, the rows before the first complete window excepted
    rows_written = sum(1 for _ in open(data / "slow_sorted.csv")) - 1
    first_window_rows = int(np.ceil(model_window_s() / 0.12))
    assert rows_written - first_window_rows - 1 <= row["n_rows"] <= rows_written


def model_window_s() -> float:
    meta = load_model(MODEL).meta
    return meta.window * meta.tick_s


def test_bad_inputs_are_one_line_errors(tmp_path, capsys):
    assert main(["--onnx", str(tmp_path / "none.onnx"), "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("host.evaluate: error:") and "none.onnx" in err
    assert len(err.strip().splitlines()) == 1
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "x_sorted.csv").write_text("a,b\n1,2\n")
    assert main(["--onnx", str(MODEL), "--data", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "x_sorted.csv" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
