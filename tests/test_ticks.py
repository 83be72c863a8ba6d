"""Tick assembly: latest value and age, live and offline agreeing."""

from __future__ import annotations

import numpy as np
import pytest

from host.core.camera_file import CameraSample, write_camera
from host.core.session import NodeInfo, Point, SessionMeta
from host.link.ticks import (
    TickAssembler,
    TimedReading,
    derive_ticks,
    interpolate_camera,
    interpolate_heading,
)
from host.runtime.output import TruthColumns
from host.runtime.state import truth_snapshot
from host.runtime.truth import CameraTruth, RunningComparison


def test_assembler_latest_value_and_age():
    asm = TickAssembler([0, 1])
    rssi, age = asm.sample(0.0)
    assert np.isnan(rssi).all() and np.isnan(age).all()
    asm.add(0.01, 0, -50)
    asm.add(0.03, 0, -52)
    asm.add(0.02, 7, -40)  # not one of ours: counted, ignored
    rssi, age = asm.sample(0.05)
    assert rssi[0] == -52 and age[0] == pytest.approx(0.02)
    assert np.isnan(rssi[1])
    assert asm.unknown_node_readings == 1


def test_derive_ticks_matches_live_assembly():
    rng = np.random.default_rng(0)
    readings = [TimedReading(float(t), int(n), float(-50 - n - rng.integers(0, 5)))
                for t, n in zip(np.sort(rng.uniform(0, 2, 200)), rng.integers(0, 3, 200),
                                strict=True)]
    table = derive_ticks(readings, [], node_ids=(0, 1, 2), wap=Point(0, 0), tick_s=0.05,
                         start_s=0.0, end_s=2.0)
    assert len(table) == 41
    asm = TickAssembler((0, 1, 2))
    pending = iter(sorted(readings, key=lambda r: r.t_s))
    nxt = next(pending, None)
    for k, t in enumerate(table.t_s):
        while nxt is not None and nxt.t_s <= t:
            asm.add(nxt.t_s, nxt.node_id, nxt.rssi_dbm)
            nxt = next(pending, None)
        rssi, age = asm.sample(t)
        np.testing.assert_array_equal(rssi, table.rssi_dbm[k])
        np.testing.assert_allclose(age, table.age_s[k], atol=1e-5)


def test_camera_gaps_are_not_bridged():
    cam = [CameraSample(0.0, 0.0, 0.0, 1.0), CameraSample(0.1, 1.0, 0.0, 1.0),
           CameraSample(0.15, 9.0, 9.0, 0.0),  # untrusted: ignored
           CameraSample(1.0, 2.0, 0.0, 1.0)]
    x, y = interpolate_camera(cam, np.array([0.05, 0.1, 0.5, 1.0, 1.5]))
    assert x[0] == pytest.approx(0.5) and x[1] == pytest.approx(1.0)
    assert np.isnan(x[2])  # 0.9 s between trusted samples: a gap
    assert x[3] == pytest.approx(2.0)
    assert np.isnan(x[4])  # after the last sample


def test_heading_interpolates_the_short_way_round_and_not_across_gaps():
    cam = [CameraSample(0.0, 0.0, 0.0, 1.0, 350.0, 7, "marker"),
           CameraSample(0.1, 0.0, 0.0, 1.0, 10.0, 7, "marker"),  # through 0, not back round
           CameraSample(0.15, 0.0, 0.0, 1.0),  # trusted but no heading yet
           CameraSample(0.2, 0.0, 0.0, 1.0, 20.0, None, "motion"),
           CameraSample(0.25, 9.0, 9.0, 0.0),
           CameraSample(1.0, 0.0, 0.0, 1.0, 90.0, 7, "marker")]
    heading, source = interpolate_heading(cam, np.array([0.05, 0.1, 0.15, 0.2, 0.5, 1.0]))
    assert heading[0] == pytest.approx(0.0) and heading[1] == pytest.approx(10.0)
    assert heading[2] == pytest.approx(15.0) and source[2] == "marker"  # 0.1 s apart
    assert heading[3] == pytest.approx(20.0) and source[3] == "motion"
    assert np.isnan(heading[4]) and source[4] == "none"  # 0.8 s without a heading
    assert heading[5] == pytest.approx(90.0)


def test_live_truth_gives_the_heading_beside_the_position(tmp_path):
    meta = SessionMeta(name="s", source="collect", tick_s=0.05, wap=Point(0.0, 0.0),
                       nodes=[NodeInfo(0, "target")])
    write_camera(tmp_path / "camera.csv",
                 [CameraSample(0.05 * k, 1.0 + 0.01 * k, 2.0, 1.0, 30.0 + k, 7, "marker")
                  for k in range(5)] + [CameraSample(0.25, 1.05, 2.0, 1.0, 40.0, None,
                                                     "motion")])
    truth = CameraTruth.from_session(tmp_path, meta, 0.05)
    assert truth is not None and truth.position_at(0.1) == pytest.approx((1.02, 2.0))
    assert truth.heading_at(0.1) == (pytest.approx(32.0), "marker")
    assert truth.heading_at(0.25) == (pytest.approx(40.0), "motion")
    assert truth.heading_at(5.0) is None
    columns = TruthColumns(0, truth.at(0.1), RunningComparison(None))
    shown = truth_snapshot(columns, 0.1, truth.position_at, truth.heading_at)
    assert shown.heading == (pytest.approx(32.0), "marker")


def test_distance_is_to_the_wap():
    cam = [CameraSample(t, 3.0, 4.0, 1.0) for t in (0.0, 0.05, 0.1)]
    table = derive_ticks([TimedReading(0.0, 0, -50)], cam, node_ids=(0,), wap=Point(0.0, 0.0))
    np.testing.assert_allclose(table.distance_m, 5.0)


def test_derive_ticks_needs_something():
    with pytest.raises(ValueError, match="nothing to derive"):
        derive_ticks([], [], node_ids=(0,), wap=Point(0, 0))
