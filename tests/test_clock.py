"""The coordinator->host clock fit: on the lower envelope, through drift, bursts and reboots."""

from __future__ import annotations

import numpy as np
import pytest
from support.streams import DATA_DIR, coordinator_stream

from host.collect.rebuild import align_readings, decode_raw
from host.link.clock import fit_clock
from host.link.protocol import FrameDecoder, Reading


def jittered(n: int, seconds: float, seed: int, drift_ppm: float = 40.0):
    rng = np.random.default_rng(seed)
    coord_ms = np.round(np.sort(rng.uniform(0, seconds, n)) * 1000.0) + 7_000_000
    true = 12.0 + (1 + drift_ppm * 1e-6) * (coord_ms - 7_000_000) / 1000.0
    delay = 0.001 + rng.exponential(0.004, n)
    burst = rng.random(n) < 0.02  # a busy host: some frames arrive up to 0.8 s late
    delay[burst] += rng.uniform(0.0, 0.8, burst.sum())
    return coord_ms, true, true + delay


def test_fit_recovers_drift_and_never_places_a_reading_after_it_arrived():
    coord_ms, true, host = jittered(20_000, 900.0, seed=1)
    fit = fit_clock(coord_ms, host)
    assert len(fit.segments) == 1
    assert fit.segments[0].rate == pytest.approx(1 + 40e-6, abs=2e-6)
    aligned = fit.aligned()
    assert (aligned <= host + 1e-9).all()  # the envelope lies below every arrival
    # What is left is the minimum USB delay (1 ms), not the jitter (4 ms mean, bursts).
    err = aligned - true
    assert np.abs(err - 0.001).max() < 0.001
    assert fit.segments[0].median_delay_s == pytest.approx(0.004 * np.log(2), abs=0.0005)


def test_mean_or_least_squares_would_be_smeared_but_envelope_is_not():
    coord_ms, true, host = jittered(5_000, 300.0, seed=2)
    aligned = fit_clock(coord_ms, host).aligned()
    slope, icpt = np.polyfit(coord_ms / 1000.0, host, 1)
    least_squares = icpt + slope * coord_ms / 1000.0
    assert np.abs(aligned - true).max() < 0.3 * np.abs(least_squares - true).max()


def test_a_reboot_starts_a_new_segment():
    c1, _, h1 = jittered(3_000, 120.0, seed=3)
    c2 = np.arange(300.0, 60_000.0, 20.0)  # millis() restarted
    h2 = h1[-1] + 3.0 + c2 / 1000.0 + 0.002
    fit = fit_clock(np.concatenate([c1, c2]), np.concatenate([h1, h2]))
    assert [s.points for s in fit.segments] == [len(c1), len(c2)]
    assert fit.segments[1].offset_s == pytest.approx(h1[-1] + 3.0, abs=0.003)


def test_short_or_single_point_sessions_fall_back_to_rate_one():
    fit = fit_clock([1000, 1000, 1400], [5.0, 5.2, 5.5])
    assert fit.segments[0].rate == 1.0
    assert fit.segments[0].host_time(1000.0) == pytest.approx(5.0)  # the earliest arrival


def test_aligned_readings_keep_ticks_from_being_smeared():
    """With arrival times, USB jitter moves readings across 50 ms ticks; aligned, the
    readings keep the coordinator's spacing."""
    stream = coordinator_stream(30.0, mean_delay_s=0.02)
    decoder = FrameDecoder()
    readings = [(t, m) for t, data in stream.chunks for m in decoder.feed(data)
                if isinstance(m, Reading)]
    timed, fit = align_readings(readings)
    offset, rate = stream.true_coord_to_host
    true = np.array([offset + rate * r.coord_ms / 1000.0 for _, r in readings])
    aligned = np.array([r.t_s for r in timed])
    arrival = np.array([t for t, _ in readings])
    assert np.abs(aligned - true - 0.001).max() < 0.002
    assert np.std(arrival - true) > 10 * np.std(aligned - true)


def test_a_stream_faster_than_real_time_keeps_arrival_times():
    """A replay at 10x real time: 30 coordinator seconds in 3 host seconds. No
    plausible clock line exists, so the points keep their arrival times."""
    coord_ms = np.arange(0.0, 30_000.0, 10.0)
    host = coord_ms / 10_000.0 + 0.002
    fit = fit_clock(coord_ms, host)
    assert not fit.segments[0].fitted
    assert np.array_equal(fit.aligned(), host)


def test_sil_capture_with_a_stalled_link_aligns_to_the_coordinator_cadence():
    """The SIL's fault stream holds a USB stall (frames up to ~0.5 s late)."""
    path = DATA_DIR / "coordinator_faults.raw"
    if not path.is_file():
        pytest.skip("tests/data/coordinator_faults.raw not produced by the SIL yet")
    readings = decode_raw(path).readings
    timed, fit = align_readings(readings)
    coord_s = np.array([r.coord_ms for _, r in readings]) / 1000.0
    arrival = np.array([t for t, _ in readings])
    aligned = fit.aligned()
    assert all(s.fitted and abs(s.rate - 1) < 1e-4 for s in fit.segments)
    assert np.ptp(arrival - coord_s) > 0.3  # the stall
    assert np.ptp(aligned - coord_s) < 0.005  # gone after alignment
    assert (aligned <= arrival + 1e-9).all()
