"""Running-centred input: each link relative to its own running mean since the session
started, the same in training (host.learning.dataset), in the held replay and live."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from host.estimation.model_input import ModelInput
from host.estimation.tracker import TrackSettings
from host.learning.dataset import SessionSeries, make_windows, with_model_input
from host.runtime.estimator import LiveEstimator
from host.runtime.onnx_model import load_model

MODEL = Path(__file__).resolve().parents[1] / "models" / "lstm.onnx"


def _series(n: int, tick: float, seed: int = 0) -> SessionSeries:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * tick
    rssi = np.column_stack([-50 + 4 * np.sin(t / 7) + rng.normal(0, 2, n),
                            *(-62 + rng.normal(0, 1, n) for _ in range(4))]).astype(np.float32)
    return SessionSeries("s", t, rssi, 2 + 0.5 * np.sin(t / 7), (0, 1, 2, 3, 4),
                         ("target", "reference", "reference", "reference", "reference"), tick)


def test_a_session_offset_disappears():
    """What a whole session adds to a link (a board's gain, the room) leaves the input
    unchanged: the point of centring."""
    s = _series(600, 0.05)
    shifted = SessionSeries(s.name, s.t_s, s.rssi_dbm + np.float32([-13, -12, -14, -11, -13]),
                            s.distance_m, s.node_ids, s.node_roles, s.tick_s)
    centre = ModelInput(running_centre=True)
    a, b = with_model_input(s, centre).rssi_dbm, with_model_input(shifted, centre).rssi_dbm
    assert np.allclose(a, b, atol=1e-3)
    assert np.allclose(a[0], 0)


def test_live_estimator_feeds_the_model_what_training_did():
    model = load_model(MODEL, threads=1)
    model.meta.model_input = replace(model.meta.model_input, running_centre=True)
    tick = model.meta.tick_s
    s = _series(300, tick, seed=2)
    offline_series = with_model_input(s, model.meta.model_input)
    offline = make_windows([offline_series], model.meta.window)
    expected = model.predict(offline.x_dbm).distance_m
    live = LiveEstimator(model, target_ids=[0], track=False)
    got = []
    for k in range(len(s.t_s)):
        for node in range(5):
            live.add(float(s.t_s[k]), node, float(s.rssi_dbm[k, node]), is_target=node == 0)
        res = live.tick(float(s.t_s[k]) + tick / 2)
        if np.isfinite(res.raw_distance_m[0]):
            got.append(float(res.raw_distance_m[0]))
            assert np.allclose(res.rssi_dbm[0], s.rssi_dbm[k], atol=1e-4)  # shown in dBm
    assert len(got) == len(expected)
    assert np.allclose(got, expected, atol=1e-5)


def test_held_series_reads_as_the_replay_of_a_slow_log():
    """A session held at 0.12 s rows reads, tick by tick, what the held replay of a log
    written every 0.12 s gives; only the windows a new row completes are kept."""
    from host.learning.dataset import held_at_row_interval
    from host.runtime.held_replay import tick_rows

    s = _series(400, 0.05, seed=4)
    held = held_at_row_interval(s, 0.12)
    row_t = s.t_s[0] + np.arange(int((s.t_s[-1] - s.t_s[0]) / 0.12) + 1) * 0.12
    logged = s.rssi_dbm[np.searchsorted(s.t_s, row_t + 1e-9, side="right") - 1]
    _, rows = tick_rows(row_t, 0.05)
    n = min(len(rows), len(held.t_s))
    assert np.array_equal(held.rssi_dbm[:n], logged[rows[:n]])
    assert held.fresh is not None and 0.35 < held.fresh.mean() < 0.5  # 0.05 / 0.12
    windows = make_windows([held], 20)
    assert held.fresh[windows.end_tick].all()
    assert len(windows) == int(held.fresh[19:].sum())
    assert np.array_equal(windows.y_m, s.distance_m[windows.end_tick])  # labels untouched
    assert held_at_row_interval(s, 0.05) is s  # at the tick nothing is held


@pytest.mark.slow
def test_repeated_evidence_gets_a_higher_evidence_temperature():
    """A window's evidence counted once per tick while it barely changes makes the filter
    over-sure; the fitted evidence temperature must grow with the repetition, also when
    the fit uses only a fold's first sessions (calibration.head)."""
    from host.learning.calibration import FoldEvidence, choose_tracking, head

    rng = np.random.default_rng(7)
    edges = np.linspace(1.0, 4.0, 31)
    centres = (edges[:-1] + edges[1:]) / 2
    t = np.arange(4000) * 0.05
    y = 2.5 + 0.8 * np.sin(t / 40)
    segment = np.repeat([0, 1], len(t) // 2)

    def fold(repeat: int) -> FoldEvidence:
        noisy = np.repeat(y[::repeat] + rng.normal(0, 0.4, len(y[::repeat])), repeat)[:len(y)]
        p = np.exp(-0.5 * ((centres[None, :] - noisy[:, None]) / 0.4) ** 2)
        return FoldEvidence(p / p.sum(axis=1, keepdims=True), y, t, segment, edges)

    first = head(fold(1), limit=2500)
    assert len(first.y_m) == 2000 and (first.segment == 0).all()  # whole sessions only
    chosen = []
    for repeat in (1, 20):
        folds = [[fold(repeat)], [fold(repeat)]]
        _, shipped, posts = choose_tracking(folds, [TrackSettings(max_speed_mps=0.1)] * 2, 0.8)
        assert [len(p) for p in posts] == [len(t), len(t)]
        chosen.append(shipped.temperature)
    assert chosen[1] > chosen[0]
