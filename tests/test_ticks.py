"""Tick assembly: latest value and age, live and offline agreeing."""

from __future__ import annotations

import numpy as np
import pytest

from host.core.session import CameraSample, Point
from host.link.ticks import TickAssembler, TimedReading, derive_ticks, interpolate_camera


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


def test_distance_is_to_the_wap():
    cam = [CameraSample(t, 3.0, 4.0, 1.0) for t in (0.0, 0.05, 0.1)]
    table = derive_ticks([TimedReading(0.0, 0, -50)], cam, node_ids=(0,), wap=Point(0.0, 0.0))
    np.testing.assert_allclose(table.distance_m, 5.0)


def test_derive_ticks_needs_something():
    with pytest.raises(ValueError, match="nothing to derive"):
        derive_ticks([], [], node_ids=(0,), wap=Point(0, 0))
