"""The live estimator with a heading per target: the filter weighs the path-loss law of
the reading minus g(heading), the pattern is learned label-free or taken from a file, a
stale heading is not used, and the state says which."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from host.estimation.antenna import HeadingPattern
from host.runtime.estimator import LiveEstimator
from host.runtime.onnx_model import load_model
from host.runtime.state import target_states

MODEL = Path(__file__).resolve().parents[1] / "models" / "lstm.onnx"
PATTERN = HeadingPattern(np.array([3.0, -1.0, 1.0, 0.0]), np.eye(4) * 0.01)


def _readings(n: int, tick: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, headings (30 s each of 90, 0, -90, 180) and (n, 5) RSSI whose target column
    carries PATTERN."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * tick
    heading = np.array([90.0, 0.0, -90.0, 180.0])[(t // 30).astype(int) % 4]
    target = -50 + 2 * np.sin(t / 40) + PATTERN.gain_db(heading) + rng.normal(0, 1, n)
    refs = [-62 + rng.normal(0, 1, n) for _ in range(4)]
    return t, heading, np.column_stack([target, *refs]).astype(np.float32)


def _run(live: LiveEstimator, t, rssi, heading=None, until=None):
    results = []
    for k in range(len(t) if until is None else until):
        if heading is not None:
            live.add_heading(float(t[k]), 0, float(heading[k]) % 360.0)
        for node in range(5):
            live.add(float(t[k]), node, float(rssi[k, node]), is_target=node == 0)
        results.append(live.tick(float(t[k]) + 0.01))
    return results


def test_a_fitted_pattern_corrects_the_filters_path_loss_evidence_not_the_networks_input():
    """The shipped network was trained on readings with g in them: it reads them as they
    come (the same window probabilities as without a heading), and the filter weighs
    the path-loss law of the corrected reading once it is warm."""
    model = load_model(MODEL, threads=1)
    t, heading, rssi = _readings(1200, model.meta.tick_s)
    with_heading = _run(LiveEstimator(model, target_ids=[0], antenna=PATTERN), t, rssi, heading)
    without = _run(LiveEstimator(model, target_ids=[0]), t, rssi)
    raw_a = np.array([r.raw_distance_m[0] for r in with_heading])
    raw_b = np.array([r.raw_distance_m[0] for r in without])
    assert np.isfinite(raw_a).sum() > 1000
    np.testing.assert_allclose(raw_a, raw_b, atol=1e-5, equal_nan=True)
    a = np.array([r.distance_m[0] for r in with_heading])
    b = np.array([r.distance_m[0] for r in without])
    warm_s = with_heading[-1].pattern[0].path_loss
    assert warm_s is not None and warm_s.warm
    assert np.nanmax(np.abs(a - b)[-200:]) > 0.01  # the law moved the estimate
    # until the law is warm (20 s of readings), the filter is the network's alone
    np.testing.assert_allclose(a[:300], b[:300], atol=1e-6, equal_nan=True)
    state = with_heading[-1].pattern[0]
    assert state.source == "file" and state.settled
    assert without[-1].pattern == ()
    published = target_states(with_heading[-1], np.asarray(model.meta.bin_edges_m),
                              "lab")[0]["heading"]
    law = published["pattern"]["path_loss"]
    assert law["warm"] is True and law["exponent"] == 2.0 and law["sigma_db"] >= 1.0
    # ... and the raw reading is still what is shown.
    assert np.allclose(with_heading[-1].rssi_dbm[0, 0], rssi[-1, 0])


def test_without_the_law_the_heading_changes_nothing_for_a_network_on_raw_readings():
    model = load_model(MODEL, threads=1)
    t, heading, rssi = _readings(500, model.meta.tick_s)
    off = _run(LiveEstimator(model, target_ids=[0], antenna=PATTERN, path_loss=None), t, rssi,
               heading)
    without = _run(LiveEstimator(model, target_ids=[0]), t, rssi)
    np.testing.assert_allclose([r.distance_m[0] for r in off],
                               [r.distance_m[0] for r in without], atol=1e-6, equal_nan=True)
    assert off[-1].pattern[0].path_loss is None


@pytest.mark.slow
def test_the_pattern_is_learned_from_a_flat_start_and_a_stale_heading_is_not_used():
    model = load_model(MODEL, threads=1)
    tick = model.meta.tick_s
    t, heading, rssi = _readings(int(130 / tick), tick, seed=3)
    live = LiveEstimator(model, target_ids=[0], heading_max_age_s=1.0)
    first = _run(live, t[:2], rssi[:2], heading[:2])[-1].pattern[0]
    assert not first.settled and first.source == "learned" and first.readings == 2
    results = _run(live, t[2:], rssi[2:], heading[2:])
    state = results[-1].pattern[0]
    truth = HeadingPattern(PATTERN.coefficients, PATTERN.covariance,
                           live.heading_evidence.terms[0].pattern.support_deg)
    assert abs(state.peak_to_peak_db - truth.peak_to_peak_db()) < 1.5
    # Readings go on, headings stop: after the limit the heading is not used.
    later = t[-1] + tick * (1 + np.arange(40))
    for k, tk in enumerate(later):
        for node in range(5):
            live.add(float(tk), node, float(rssi[k, node]), is_target=node == 0)
        last = live.tick(float(tk) + 0.01)
    published = target_states(last, np.asarray(model.meta.bin_edges_m), "lab")[0]["heading"]
    assert published["used"] is False and published["fresh"] is False
    assert published["pattern"]["source"] == "learned"
    assert published["pattern"]["peak_to_peak_db"] > 0
    # ... and a stale heading leaves the readings as they are: the same input as none.
    assert live.heading_evidence.corrected(
        np.float32([-50, -60, -60, -60, -60]), np.zeros(5), float(later[-1]),
        np.float32([np.nan]), live.node_ids, live.target_ids, live.tracker)[0] == -50


def test_the_offline_heading_track_states_what_the_live_estimator_states():
    """host.evaluate --heading-sim scores heading_track.track_heading; fed the live
    estimator's own window probabilities at its ticks, it states the same distances
    and learns the same law (to float32's rounding of the readings the live path
    holds)."""
    from host.estimation.heading_term import HeadingTerm
    from host.estimation.heading_track import track_heading
    from host.estimation.tracker import stated_summary

    model = load_model(MODEL, threads=1)
    tick = model.meta.tick_s
    t, heading, rssi = _readings(int(120 / tick), tick, seed=7)
    live = LiveEstimator(model, target_ids=[0])
    results = _run(live, t, rssi, heading)
    seen = np.array([np.isfinite(r.probabilities[0]).all() for r in results])
    rows = np.flatnonzero(seen)
    probabilities = np.array([results[k].probabilities[0] for k in rows])
    track = track_heading(t[rows] + 0.01, rows, probabilities, t, np.mod(heading, 360.0),
                          rssi[:, 0], np.asarray(model.meta.bin_edges_m), live.settings,
                          HeadingTerm())
    offline = stated_summary(track.posterior, np.asarray(model.meta.bin_edges_m),
                             live.settings).distance_m
    online = np.array([results[k].distance_m[0] for k in rows])
    assert len(rows) > 2000 and track.path_loss.warm
    assert np.max(np.abs(offline - online)) < 1e-5
    assert abs(track.path_loss.level_db - live.heading_evidence.laws[0].level_db) < 1e-5
