"""One input specification: for every combination ModelInput allows, training's windows,
the held replay's and the live estimator's are the same arrays, bit for bit, on one
recording; the combination it cannot honour is refused in one line everywhere."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from host.core.errors import InputError
from host.estimation.model_input import ModelInput, column_order
from host.learning.config import TrainConfig
from host.learning.dataset import SessionSeries, make_windows, with_model_input
from host.runtime.estimator import LiveEstimator
from host.runtime.held_replay import replay_held
from host.runtime.onnx_model import DistanceModel, ModelError, load_model

MODEL = Path(__file__).resolve().parents[1] / "models" / "lstm.onnx"
SETTLE_S = 3.01  # the level settles inside the recording, after some windows are complete

ALLOWED = {
    "raw": ModelInput(),
    "running centre": ModelInput(running_centre=True),
    "reference level": ModelInput(reference_settle_s=SETTLE_S),
    "zeroed references": ModelInput(zero_references=True),
    "running centre + zeroed references": ModelInput(running_centre=True,
                                                     zero_references=True),
    "reference level + zeroed references": ModelInput(reference_settle_s=SETTLE_S,
                                                      zero_references=True),
}
REFUSED = {
    "running centre + reference level": ModelInput(SETTLE_S, running_centre=True),
    "all three": ModelInput(SETTLE_S, running_centre=True, zero_references=True),
}


def _recording(n: int, tick_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, rssi) of the target and four references; two references are first heard late
    (the level starts when every reference is heard), the target later still."""
    rng = np.random.default_rng(11)
    t = np.arange(n) * tick_s
    rssi = np.column_stack([-50 + 4 * np.sin(t / 3) + rng.normal(0, 2, n),
                            *(-62 + k + rng.normal(0, 1.5, n) for k in range(4))])
    rssi = np.round(rssi, 2).astype(np.float32)
    rssi[:25, 0] = np.nan
    rssi[:9, 2] = np.nan
    rssi[:14, 4] = np.nan
    return t, rssi


def _feed_live(live: LiveEstimator, t: np.ndarray, rssi: np.ndarray,
               ids: tuple[int, ...], target: int) -> None:
    """The recording's readings into the live estimator as a port would give them, one
    tick per row."""
    for k in range(len(t)):
        for j, node in enumerate(ids):
            if np.isfinite(rssi[k, j]):
                live.add(float(t[k]), node, float(rssi[k, j]), is_target=node == target)
        live.tick(float(t[k]))


def _recorded_predict(model: DistanceModel) -> list[np.ndarray]:
    """What `model.predict` is handed from now on (it still runs onnxruntime)."""
    seen: list[np.ndarray] = []
    real = model.predict

    def predict(rssi_dbm: np.ndarray):  # noqa: ANN202 - the real one's return
        seen.append(np.array(rssi_dbm, copy=True))
        return real(rssi_dbm)

    model.predict = predict  # type: ignore[method-assign]
    return seen


@pytest.fixture(scope="module")
def onnx_model() -> DistanceModel:
    return load_model(MODEL, threads=1)


@pytest.mark.parametrize("name", sorted(ALLOWED))
def test_training_held_replay_and_live_feed_the_network_the_same_bits(
        onnx_model: DistanceModel, name: str) -> None:
    spec = ALLOWED[name]
    meta = dataclasses.replace(onnx_model.meta, model_input=spec)
    meta.validate()
    model = load_model(MODEL, threads=1)
    model.meta = meta  # the same network, told its input is made this way
    t, rssi = _recording(240, meta.tick_s)
    ids = tuple(meta.node_ids)

    series = SessionSeries("rec", t, rssi, np.full(len(t), 2.0), ids, tuple(meta.node_roles),
                           meta.tick_s)
    training = make_windows([with_model_input(series, spec)], meta.window).x_dbm

    held_seen = _recorded_predict(model)
    order = ids[::-1]  # the recording's columns in another order than the model's
    replay_held(model, t, rssi[:, column_order(ids, order)], order)
    held = np.concatenate(held_seen)

    live_seen = _recorded_predict(model)
    target = ids[meta.target_column]
    live = LiveEstimator(model, target_ids=[target], track=False)
    _feed_live(live, t, rssi, ids, target)
    online = np.concatenate(live_seen)

    assert training.dtype == held.dtype == online.dtype == np.float32
    assert len(training) == len(t) - 25 - meta.window + 1
    assert training.tobytes() == held.tobytes()
    assert training.tobytes() == online.tobytes()
    refs = [j for j in range(meta.n_nodes) if j != meta.target_column]
    if spec.zero_references:  # zeroed is 0, whatever the level
        assert not training[..., refs].any()
    if spec.levelled:  # the windows cut while the level settled read it as it was then
        settling = with_model_input(series, spec).level_dbm
        assert len(np.unique(settling[np.isfinite(settling)])) > 10


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_a_combination_that_cannot_be_honoured_is_refused_in_one_line(
        onnx_model: DistanceModel, name: str, tmp_path: Path) -> None:
    spec = REFUSED[name]
    with pytest.raises(InputError) as exc:
        spec.validate()
    assert "\n" not in str(exc.value) and "running_centre" in str(exc.value)
    recipe = tmp_path / "recipe.json"
    with pytest.raises(InputError, match=str(recipe)) as exc:
        TrainConfig.from_dict(dataclasses.asdict(spec), recipe)
    assert "\n" not in str(exc.value)
    meta = dataclasses.replace(onnx_model.meta, model_input=spec)
    with pytest.raises(ModelError) as bad:
        meta.validate()
    assert "\n" not in str(bad.value) and "cannot be combined" in str(bad.value)


def _headings(t: np.ndarray) -> np.ndarray:
    """The robot turning (a full turn every 6 s), with a gap without heading (rows
    100-129) and none before row 5."""
    heading = np.mod(60.0 * t + 17.0, 360.0)
    heading[100:130] = np.nan
    heading[:5] = np.nan
    return heading


@pytest.mark.parametrize("name", sorted(ALLOWED))
def test_with_heading_the_three_paths_correct_the_target_the_same_way_before_the_input(
        onnx_model: DistanceModel, name: str) -> None:
    """A held-out session's heading correction (label-free, from a flat start) comes
    before ModelInput in training, in the held replay and live, bit for bit."""
    from host.core.camera_file import CameraSample
    from host.learning.dataset import with_heading
    from host.learning.heading import tick_headings
    from host.link.heading_input import HeadingRecord, HeadingTimeline
    from host.runtime.held_replay import RowHeading

    spec = ALLOWED[name]
    meta = dataclasses.replace(onnx_model.meta, model_input=spec,
                               heading_corrected=True)
    meta.validate()
    model = load_model(MODEL, threads=1)
    model.meta = meta
    t, rssi = _recording(240, meta.tick_s)
    camera = [CameraSample(float(tk), 0.0, 0.0, 1.0, float(h), None, "marker")
              for tk, h in zip(t, _headings(t), strict=True)]
    heading = tick_headings(camera, t)  # the gap's first second keeps the last heading
    assert np.isnan(heading[:5]).all() and np.isfinite(heading[100:120]).all()
    assert np.isnan(heading[121:130]).all()
    rssi[:, 0] += np.nan_to_num(5.0 * np.cos(np.radians(heading - 40.0))).astype(np.float32)
    ids = tuple(meta.node_ids)
    heard = np.where(np.arange(len(t)) >= 25, t, np.nan)  # the target first heard at row 25

    series = SessionSeries("rec", t, rssi, 1.5 + np.abs(np.sin(t / 4)), ids,
                           tuple(meta.node_roles), meta.tick_s, heading_deg=heading,
                           heard_t_s=heard)
    windows = make_windows([with_model_input(with_heading(series), spec)], meta.window)
    training = windows.x_label_free_dbm
    assert training is not None and windows.heading_corrected

    held_seen = _recorded_predict(model)
    replay_held(model, t, rssi, ids, RowHeading(heading))
    held = np.concatenate(held_seen)

    live_seen = _recorded_predict(model)
    target = ids[meta.target_column]
    timeline = HeadingTimeline("file", [HeadingRecord(c.t_s, target, c.heading_deg)
                                        for c in camera if np.isfinite(c.heading_deg)])
    live = LiveEstimator(model, target_ids=[target], track=False, headings=[timeline])
    _feed_live(live, t, rssi, ids, target)
    online = np.concatenate(live_seen)

    assert training.tobytes() == held.tobytes()
    assert training.tobytes() == online.tobytes()
    # the path-loss law weighs the same label-free reading in training's held-out folds
    # and in the held replay (NaN where no heading is in force)
    from host.runtime.held_replay import held_input, window_probabilities
    law_reading = window_probabilities(model, held_input(meta, t, rssi, ids,
                                                         RowHeading(heading))).corrected_dbm
    assert law_reading is not None and windows.target_free_dbm is not None
    np.testing.assert_array_equal(law_reading, windows.target_free_dbm)
    assert np.isnan(law_reading).any() and np.isfinite(law_reading).any()
    # the correction did something, and the labelled form (what training reads) differs
    plain = make_windows([with_model_input(series, spec)], meta.window).x_dbm
    column = meta.target_column
    assert not np.array_equal(training[..., column], plain[..., column])
    assert not np.array_equal(windows.x_dbm[..., column], training[..., column])
