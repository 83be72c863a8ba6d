"""Several boards on one robot fused as one target: the grouping, the fused reading, the
live estimator's single target, and the simulator's measure of what fusing buys."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from host.core.errors import InputError
from host.estimation.boards import BoardGroups, parse_target_groups
from host.infer.__main__ import main as infer_main
from host.runtime.estimator import LiveEstimator
from host.runtime.onnx_model import load_model

MODEL = Path(__file__).resolve().parents[1] / "models" / "lstm.onnx"
DEMO = Path(__file__).resolve().parents[1] / "host" / "data" / "demo"


def test_groups_are_checked():
    assert parse_target_groups([[0, 5], [6, 7, 8]]) == [(0, 5), (6, 7, 8)]
    for bad, message in (([[0]], "two or more"), ([[0, 5], [5, 6]], "more than one place"),
                         ([0, 5], "list of lists"), ([[0, "5"]], "integer")):
        with pytest.raises(InputError, match=message):
            parse_target_groups(bad)


def test_the_fused_reading_cancels_opposite_patterns_and_ignores_a_board_offset():
    groups = BoardGroups([(0, 5)], max_age_s=1.0)
    t = np.arange(0, 200, 0.05)
    base = -55 + 3 * np.sin(t / 30)
    g = 4 * np.cos(np.radians(t * 3))  # the robot turning
    fused = []
    for k, tk in enumerate(t):
        groups.fuse(float(tk), 0, float(base[k] + g[k]))
        fused.append(groups.fuse(float(tk) + 0.01, 5, float(base[k] - g[k] + 6.0))[1])
    fused = np.array(fused)
    residual = fused - base
    assert np.std(residual[2000:]) < 0.2 < np.std(g)
    # A board falling silent does not move the level by its chip's offset.
    target, alone = groups.fuse(float(t[-1]) + 5.0, 0, float(base[-1] + g[-1]))
    assert target == 0 and abs(alone - (fused[-1] + g[-1])) < 1.0


def test_the_live_estimator_gives_one_target_for_a_group():
    model = load_model(MODEL, threads=1)
    live = LiveEstimator(model, target_ids=[0], target_groups=[(0, 5)])
    rng = np.random.default_rng(0)
    for k in range(60):
        t = k * model.meta.tick_s
        live.add(t, 0, -50 + rng.normal(), is_target=True)
        live.add(t, 5, -47 + rng.normal(), is_target=True)
        for ref in (1, 2, 3, 4):
            live.add(t, ref, -60 + rng.normal())
        result = live.tick(t + 0.01)
    assert list(result.target_ids) == [0]
    assert np.isfinite(result.distance_m[0])
    assert live.ignored_readings == 0


def test_infer_refuses_a_bad_group_in_one_line(capsys):
    assert infer_main(["--replay", str(DEMO), "--fast", "--quiet",
                       "--target-group", "0,x"]) == 2
    err = capsys.readouterr().err
    assert "--target-group expects comma-separated node ids" in err and "Traceback" not in err


def test_the_simulator_measures_what_two_and_four_boards_buy():
    from host.evaluate.heading import boards_study, make_session
    from host.sim.scenario import load_scenario

    scenario = load_scenario(None)
    session = make_session(scenario, 3, 700, 3.0)
    rows = boards_study(scenario, [session], (1, 2, 4), draws=100)
    assert [r.boards for r in rows] == [1, 2, 4] and rows[0].ratio == 1.0
    assert rows[2].ratio < rows[1].ratio < 0.8
