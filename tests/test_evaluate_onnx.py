"""host.evaluate --onnx: an exported model replayed over recordings at its own tick."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from host.estimation.lag import peak_lag
from host.estimation.tracker import stated_summary, track_sequence
from host.evaluate.__main__ import main
from host.evaluate.sim_to_real import truth_at_lag
from host.learning.dataset import (
    DistanceBins,
    make_windows,
    prepare_session,
    with_model_input,
)
from host.runtime.estimator import LiveEstimator
from host.runtime.held_replay import replay_held, tick_rows
from host.runtime.onnx_model import load_model
from host.runtime.track_settings import track_settings
from host.sim.generate import simulate
from host.sim.scenario import load_scenario
from host.sim.session_files import write_sim_session
from host.sim.stats import resample

pytestmark = pytest.mark.slow  # host.evaluate --onnx on simulated sessions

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
    series = prepare_session(load_session(session_dir))
    series = with_model_input(series, model.meta.model_input)  # as training made it
    windows = make_windows([series], model.meta.window)
    pred = model.predict(windows.x_dbm)
    raw = pred.distance_m.astype(float)
    truth = windows.y_m
    assert row["n_rows"] == len(truth)
    assert row["raw_mae_cm"]["value"] == pytest.approx(np.mean(np.abs(raw - truth)) * 100,
                                                       abs=1e-3)
    # The scored estimate is the filter's, run over the same windows' probabilities with
    # the settings host.infer takes from the model (every tick brings a new row here).
    settings, _ = track_settings(model.meta)
    edges = np.asarray(model.meta.bin_edges_m)
    post = track_sequence(pred.probabilities, windows.t_s, edges, settings)
    estimate = stated_summary(post, edges, settings).distance_m
    # within 0.1 cm: the replay's ticks lie on an exact grid while the session's stamps
    # jitter by a millisecond or so, which moves the motion prior's Δt a little (how much
    # depends on the model's prior: 0.053 cm for the file shipped on 2026-12-21)
    assert row["mae_cm"]["value"] == pytest.approx(np.mean(np.abs(estimate - truth)) * 100,
                                                   abs=0.1)
    c = model.meta.constant_prediction_m
    assert row["constant_m"] == c
    assert row["constant_mae_cm"]["value"] == pytest.approx(np.mean(np.abs(c - truth)) * 100,
                                                            abs=1e-3)
    # (the same stamp jitter: within 0.005)
    assert row["corr"]["value"] == pytest.approx(np.corrcoef(estimate, truth)[0, 1], abs=5e-3)
    bins = DistanceBins(np.asarray(model.meta.bin_edges_m))
    hit = np.mean(bins.label(estimate) == bins.label(truth))
    assert row["bin_accuracy"]["value"] == pytest.approx(hit, abs=0.01)  # (the same jitter)
    for key in ("mae_cm", "constant_mae_cm", "corr", "bin_accuracy"):
        assert np.isfinite([row[key]["lo"], row[key]["hi"]]).all()
        assert row[key]["lo"] <= row[key]["hi"]
    # the lag diagnostics: the estimate's best correlation is at least its in-step one
    interval = row["row_interval_s"]
    assert abs(row["estimate_peak_lag_s"] - peak_lag(truth, estimate, interval)[0]) <= 2.0
    assert row["estimate_peak_corr"] >= row["corr"]["value"] - 1e-9
    assert np.isfinite(row["rssi_peak_lag_s"])
    # ... and what a perfect reading of a signal that late would score, on the same rows
    # as its constant (within 1 %: the replay's grid against the session's jittered
    # stamps, as above; the exact semantics are tested below)
    late, late_constant = truth_at_lag(truth, row["rssi_peak_lag_s"], interval, c)
    assert row["truth_at_rssi_lag_mae_cm"] == pytest.approx(late, rel=0.01)
    assert row["truth_at_rssi_lag_constant_mae_cm"] == pytest.approx(late_constant, rel=0.01)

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


def test_held_replay_filters_as_the_live_estimator_does():
    """Rows slower than the tick are held; the filter takes evidence only when a new row
    arrives, in the live estimator and in the replay alike: same estimates, tick by tick."""
    model = load_model(MODEL)
    tick = model.meta.tick_s
    rng = np.random.default_rng(3)
    t_rows = np.arange(0, 40.0, 0.12)
    rssi = np.column_stack([-55 + 3 * np.sin(t_rows / 5) + rng.normal(0, 2, len(t_rows)),
                            *(-60 + rng.normal(0, 1, len(t_rows)) for _ in range(4))])
    held = replay_held(model, t_rows, rssi, (0, 1, 2, 3, 4))
    live = LiveEstimator(model, target_ids=[0], max_age_s=5.0, stale_after_s=5.0)
    ticks, rows = tick_rows(t_rows, tick)
    out = {}
    for t, r in zip(ticks, rows, strict=True):
        if r == 0 or rows[max(0, np.searchsorted(ticks, t) - 1)] != r:
            for node in range(5):  # a new row: every node's reading arrives
                live.add(float(t_rows[r]), node, float(rssi[r, node]), is_target=node == 0)
        res = live.tick(float(t))
        if np.isfinite(res.distance_m[0]):
            out[round(float(t), 6)] = float(res.distance_m[0])
    mine = np.array([out[round(float(t), 6)] for t in held.t_s])
    assert len(mine) > 500
    assert np.allclose(mine, held.distance_m, atol=1e-5)
    # held ticks repeat the estimate of the last new row
    same_row = np.flatnonzero(np.diff(held.row) == 0) + 1
    assert np.array_equal(held.distance_m[same_row], held.distance_m[same_row - 1])


def test_running_centre_is_causal_and_matches_training():
    from host.estimation.model_input import ModelInput, running_mean

    rng = np.random.default_rng(5)
    x = rng.normal(-60, 4, (200, 3)).astype(np.float32)
    x[:7, 1] = np.nan  # a node first heard at row 7
    centred = ModelInput(running_centre=True).rows(x)
    assert np.isnan(centred[:7, 1]).all() and centred[7, 1] == 0 and centred[0, 0] == 0
    assert np.allclose(centred, x - running_mean(x), atol=1e-4, equal_nan=True)
    later = x.copy()
    later[100:] += 30  # the future never moves the past
    assert np.allclose(ModelInput(running_centre=True).rows(later)[:100], centred[:100],
                       equal_nan=True)


def test_a_session_without_rows_is_a_one_line_error(sim_result, tmp_path, capsys):
    session_dir = write_sim_session(sim_result, tmp_path / "rec")
    ticks = session_dir / "ticks.csv"
    ticks.write_text(ticks.read_text().splitlines()[0] + "\n")  # the header alone
    assert main(["--onnx", str(MODEL), "--data", str(session_dir)]) == 2
    err = capsys.readouterr().err
    assert str(ticks) in err and "0 rows" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_truth_at_lag_scores_the_distance_that_late_against_the_distance_now() -> None:
    # a robot moving 0.5 m per 1 s row: one row late is 50 cm off; early is the same
    # pairs; a NaN row (not scored) leaves its pairs out, and the constant is scored on
    # exactly the rows kept
    truth = np.array([1.0, 1.5, 2.0, np.nan, 3.0, 3.5])
    late, constant = truth_at_lag(truth, 1.0, 1.0, 2.0)
    assert late == pytest.approx(50.0)  # pairs (1.5,1), (2,1.5), (3.5,3)
    assert constant == pytest.approx(100 * np.mean(np.abs(2.0 - np.array([1.5, 2.0, 3.5]))))
    assert truth_at_lag(truth, -1.0, 1.0, 2.0)[0] == pytest.approx(50.0)
    assert truth_at_lag(truth, 0.0, 1.0, 2.0)[0] == 0.0
    assert np.isnan(truth_at_lag(truth, float("nan"), 1.0, 2.0)[0])
    assert np.isnan(truth_at_lag(truth, 9.0, 1.0, 2.0)[0])  # beyond the recording
