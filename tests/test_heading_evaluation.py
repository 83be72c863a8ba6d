"""host.evaluate --heading-sim on one short simulated session: every variant scored on the
same rows beside the constant, the direction filter's pieces, the settling measure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from host.estimation.antenna import HeadingPattern
from host.estimation.direction import DirectionSettings, directional_kernels, shifts_needed
from host.evaluate.__main__ import main as evaluate_main
from host.evaluate.heading import first_turn_s, settle_time_s


def test_heading_sim_prints_every_variant_beside_the_constant(tmp_path, capsys):
    out = tmp_path / "h.md"
    assert evaluate_main(["--heading-sim", "--sessions", "1", "--minutes", "2", "--quiet",
                          "--out", str(out)]) == 0
    table = out.read_text()
    row = next(line for line in table.splitlines() if line.startswith("| day3-seed700"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    rows, constant = int(cells[1]), float(cells[2])
    assert rows > 2000 and 20 < constant < 200
    maes = [float(c.split()[0]) for c in cells[3:8]]
    assert all(0 < m < 200 for m in maes)
    assert "**pooled**" in table and "protocol `loso`" in table
    assert "heading-oracle: pooled" in capsys.readouterr().out


def test_direction_kernels_drift_the_right_way():
    approach, recede = directional_kernels(0.5, 2.0, 30, 1e-3)
    start = np.zeros(30)
    start[15] = 1.0
    assert (approach @ start) @ np.arange(30) < 15 < (recede @ start) @ np.arange(30)
    np.testing.assert_allclose(approach.sum(axis=0), 1.0)
    assert shifts_needed(DirectionSettings(deltas_db=(0.0, 2.0))) == [-2.0, 0.0, 2.0]


def test_settling_is_the_time_from_which_the_fit_stays_within_2_db():
    truth = HeadingPattern(np.array([0.0, 3.0]), np.zeros((2, 2)))  # 6 dB peak to peak
    fits = [HeadingPattern(np.array([0.0, a]), np.zeros((2, 2))) for a in (0, 2.5, 1.5, 2.5, 3)]
    assert settle_time_s(list(zip([0.0, 1, 2, 3, 4], fits, strict=True)), truth) == 3.0
    t = np.arange(10.0)
    assert first_turn_s(t, np.array([90.0] * 4 + [0.0] * 6)) == 4.0


def test_heading_sim_needs_no_data_but_plain_evaluation_does(capsys):
    assert evaluate_main(["--onnx", str(Path("models/lstm.onnx"))]) == 2
    assert "--data is required" in capsys.readouterr().err


def test_direction_on_a_recording_scores_plain_as_sim_to_real_does(tmp_path):
    from host.evaluate.heading import direction_on_recording
    from host.evaluate.sim_to_real import evaluate_onnx
    from host.learning.dataset import load_sessions
    from host.runtime.onnx_model import load_model

    demo = Path(__file__).resolve().parents[1] / "host" / "data" / "demo"
    onnx = Path(__file__).resolve().parents[1] / "models" / "lstm.onnx"
    scores = direction_on_recording(load_model(onnx, threads=1),
                                    load_sessions(demo)[0].ticks)
    reference = evaluate_onnx(onnx, demo, n_boot=10)[0]
    assert scores["plain"].mae_cm == pytest.approx(
        reference["mae_cm"]["value"], abs=1e-6)
    assert len(scores["direction"].abs_err_m) == reference["n_rows"]
    assert 0 < scores["direction"].mae_cm < scores["direction"].constant_mae_cm


def test_the_simulator_returns_the_heading_and_the_antenna_term_it_drove():
    """SimResult's heading agrees with the simulated camera's marker heading (0.7° noise),
    and its antenna term is in the target's RSSI: removing it halves what the path-loss
    law leaves."""
    from host.evaluate.heading import make_session
    from host.sim.scenario import load_scenario

    session = make_session(load_scenario(None), 3, 700, 10.0)  # turns within 10 min
    sim = session.sim
    assert set(sim.truth_heading_deg) == set(sim.truth_antenna_db) == set(sim.truth_xy)
    track = sim.camera
    assert track.heading_deg is not None
    mine = np.interp(track.t_s, sim.truth_t, np.unwrap(np.radians(session.heading_deg)))
    seen = np.isfinite(track.heading_deg) & (track.quality > 0)
    gap = np.angle(np.exp(1j * (np.radians(track.heading_deg[seen]) - mine[seen])))
    assert np.median(np.abs(np.degrees(gap))) < 2.0
    assert 0.5 < float(np.std(session.antenna_db)) < 10.0
    xy = sim.truth_xy[0]
    d = np.hypot(xy[:, 0] - sim.meta.wap.x_m, xy[:, 1] - sim.meta.wap.y_m)
    y = sim.ticks.rssi_dbm[:, session.target_column].astype(float)
    ok = np.isfinite(y)
    x = np.column_stack([np.ones(ok.sum()), np.log10(d[ok])])

    def residual_db(rssi: np.ndarray) -> float:
        return float(np.std(rssi - x @ np.linalg.lstsq(x, rssi, rcond=None)[0]))

    # about 5.1 dB about the path-loss fit, about 2.5 once the term is removed
    assert residual_db(y[ok] - session.antenna_db[ok]) < 0.6 * residual_db(y[ok])
