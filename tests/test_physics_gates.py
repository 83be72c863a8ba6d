"""Physics gates, each a status with its reason rather than a number: RSSI the
reference nodes cannot show is `implausible` live (the shipped ONNX model in
onnxruntime, readings fed as a port would), camera fixes outside the arena are no
truth, and a distance <= 0 in ticks.csv is refused naming its line."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from host.collect.rebuild import rebuild_session
from host.core.camera_file import read_camera
from host.core.session import SessionError, load_session, read_meta
from host.runtime.estimator import STATUS_IMPLAUSIBLE, STATUS_OK, LiveEstimator
from host.runtime.onnx_model import load_model
from host.runtime.state import STATE_STATUS
from host.runtime.truth import CameraTruth

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "host" / "data" / "demo"
TICK_S = 0.05
REFS = (1, 2, 3, 4)


@pytest.fixture(scope="module")
def model():  # noqa: ANN201
    return load_model(ROOT / "models" / "lstm.onnx", threads=1)


Feed = Callable[[int, np.random.Generator], dict[int, float]]  # tick -> node: dBm


def _steady(k: int, rng: np.random.Generator) -> dict[int, float]:
    return {0: -50.0 + rng.normal(0, 2), **{r: -55.0 - r + rng.normal(0, 1.5) for r in REFS}}


def _after(ticks: int, then: Feed) -> Feed:
    return lambda k, rng: _steady(k, rng) if k < ticks else then(k, rng)


CASES: dict[str, tuple[Feed, int, str | None]] = {
    # name: (readings per tick, ticks, the reason's start on the last tick; None: ok)
    "steady, plausible": (_steady, 1400, None),
    "-1 dBm on every node": (lambda k, rng: {n: -1.0 for n in (0, *REFS)}, 80,
                             "implausible: every node at once"),
    "-5 dBm on every node, after a minute": (
        _after(1300, lambda k, rng: {n: -5.0 for n in (0, *REFS)}), 1400,
        "implausible: every node at once"),
    "uniform random RSSI": (lambda k, rng: {n: float(rng.integers(-100, 0))
                                            for n in (0, *REFS)}, 80,
                            "implausible: reference node"),
    "a reference 40 dB off its settled level": (
        _after(1300, lambda k, rng: {**_steady(k, rng), 2: -17.0}), 1400,
        "implausible: reference node 2 at -17 dBm, 40 dB from its settled"),
    "the target alone loud (a person with it at the antenna)": (
        _after(1300, lambda k, rng: {**_steady(k, rng), 0: -3.0}), 1400, None),
}


@pytest.mark.slow  # up to 1400 ticks through onnxruntime each
@pytest.mark.parametrize("case", list(CASES))
def test_implausible_rssi_is_flagged_live(model, case: str) -> None:  # noqa: ANN001
    feed, ticks, reason = CASES[case]
    est = LiveEstimator(model, target_ids=[0])
    rng = np.random.default_rng(1)
    statuses = []
    for k in range(ticks):
        t = k * TICK_S
        for node, rssi in feed(k, rng).items():
            est.add(t + 0.01, node, round(rssi), is_target=node == 0)
        result = est.tick(t + TICK_S)
        statuses.append(int(result.status[0]))
    last = est.tick(ticks * TICK_S + TICK_S)
    if reason is None:
        assert int(last.status[0]) == STATUS_OK and STATUS_IMPLAUSIBLE not in statuses
    else:
        assert int(last.status[0]) == STATUS_IMPLAUSIBLE
        assert last.reasons[0].startswith(reason), last.reasons[0]
        assert np.isnan(last.distance_m[0])  # no estimate, not a number
        assert STATUS_OK not in statuses[-20:]
    assert STATE_STATUS[STATUS_IMPLAUSIBLE] == "implausible"


def _session_with_camera(tmp_path: Path, edit: Callable[[list[str]], list[str]]) -> Path:
    d = tmp_path / "s"
    shutil.copytree(DEMO, d)
    lines = (d / "camera.csv").read_text().splitlines()
    (d / "camera.csv").write_text("\n".join(edit(lines)) + "\n")
    return d


def _move(lines: list[str], rows: range, dx: float) -> list[str]:
    out = list(lines)
    for k in rows:
        t, x, y, q = out[k].split(",")
        out[k] = f"{t},{float(x) + dx},{y},{q}"
    return out


@pytest.mark.parametrize("dx, outside", [
    (1000.0, 200),  # 1 km away: a calibration gone wrong
    (-30.0, 200),
    (0.5, 0),  # half a metre: inside the margin, still truth
])
def test_camera_fixes_outside_the_arena_are_no_truth(tmp_path: Path, dx: float,
                                                     outside: int) -> None:
    d = _session_with_camera(tmp_path, lambda ls: _move(ls, range(400, 600), dx))
    report = rebuild_session(d)
    assert report.camera_outside_arena == outside
    ticks = load_session(d).ticks
    truth = CameraTruth.from_session(d, read_meta(d), TICK_S)
    assert truth is not None and truth.outside_arena == outside
    camera = read_camera(d / "camera.csv")
    moved = (camera[400].t_s + 0.3, camera[599].t_s - 0.3)
    inside = (ticks.t_s > moved[0]) & (ticks.t_s < moved[1])
    if outside:
        assert np.isnan(ticks.distance_m[inside]).all()
        assert np.isnan(truth.at(float(ticks.t_s[inside][10])))
        assert np.nanmax(ticks.distance_m) < 10  # no 1 km distance anywhere
    else:
        assert np.isfinite(ticks.distance_m[inside]).all()


@pytest.mark.parametrize("value", ["0", "-1.5", "-0.0001"])
def test_a_distance_that_is_not_one_is_refused(tmp_path: Path, value: str) -> None:
    d = tmp_path / "s"
    shutil.copytree(DEMO, d)
    lines = (d / "ticks.csv").read_text().splitlines()
    header = lines[0].split(",")
    column = header.index("distance_m")
    fields = lines[100].split(",")
    fields[column] = value
    lines[100] = ",".join(fields)
    (d / "ticks.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(SessionError, match=r"ticks.csv:101: distance_m .* is not a distance"):
        load_session(d)
