"""The heading term g(heading): harmonics, the batch fit, the label-free online estimate."""

from __future__ import annotations

import numpy as np
import pytest

from host.estimation.antenna import (
    AntennaError,
    HeadingPattern,
    OnlinePattern,
    fit_pattern,
    harmonics,
    heading_span_deg,
)


def _true() -> HeadingPattern:
    return HeadingPattern(np.array([3.0, -1.0, 1.0, 0.5]), np.zeros((4, 4)))


def test_harmonics_columns_are_cos_sin_per_order():
    x = harmonics(np.array([0.0, 90.0]), 2)
    np.testing.assert_allclose(x, [[1, 0, 1, 0], [0, 1, -1, 0]], atol=1e-12)


def test_peak_to_peak_of_a_single_harmonic_is_twice_its_amplitude():
    p = HeadingPattern(np.array([0.0, 2.5]), np.eye(2) * 0.01)
    assert p.peak_to_peak_db() == pytest.approx(5.0, abs=1e-3)
    # linearised: grad = h(90°) - h(270°) = (0, 2) -> sd = 2 * 0.1
    assert p.peak_to_peak_sd_db() == pytest.approx(0.2, rel=1e-3)
    assert p.settled
    assert not HeadingPattern.flat().settled


def test_fit_recovers_a_spin_pattern_and_says_how_well_it_fits():
    rng = np.random.default_rng(1)
    heading = np.linspace(0, 720, 800)  # two turns
    rssi = -55 + _true().gain_db(heading) + rng.normal(0, 0.5, len(heading))
    fit = fit_pattern(heading, rssi, 2)
    np.testing.assert_allclose(fit.pattern.coefficients, _true().coefficients, atol=0.1)
    assert fit.level_db == pytest.approx(-55, abs=0.1)
    assert fit.rms_db == pytest.approx(0.5, abs=0.05)
    assert fit.r2 > 0.95 and fit.heading_span_deg > 359
    assert abs(fit.pattern.peak_to_peak_db() - _true().peak_to_peak_db()) < 0.3


def test_fit_refuses_too_few_rows():
    with pytest.raises(AntennaError, match="too few"):
        fit_pattern(np.array([0.0, 10.0]), np.array([1.0, 2.0]))


def test_heading_span_counts_the_circle_covered():
    assert heading_span_deg(np.array([0.0, 90.0, 180.0])) == pytest.approx(180.0)
    assert heading_span_deg(np.array([350.0, 10.0])) == pytest.approx(20.0)


def test_online_pattern_starts_flat_and_learns_from_turning():
    rng = np.random.default_rng(2)
    t = np.arange(0, 600, 0.05)
    heading = np.tile(np.repeat([90.0, 0.0, -90.0, 180.0], 600), 10)[:len(t)]  # 30 s each
    rssi = -60 + _true().gain_db(heading) + rng.normal(0, 1.0, len(t))
    online = OnlinePattern(order=2)
    assert online.pattern().peak_to_peak_db() == 0.0
    for ti, h, y in zip(t, heading, rssi, strict=True):
        online.update(float(ti), float(h), float(y))
    p = online.pattern()
    truth = HeadingPattern(_true().coefficients, np.zeros((4, 4)), p.support_deg)
    assert abs(p.peak_to_peak_db() - truth.peak_to_peak_db()) < 0.5
    np.testing.assert_allclose(np.sort(p.support_deg), [-90, 0, 90, 180], atol=1e-6)
    assert p.settled
    corrected = online.correct(0.0, -50.0)
    assert corrected == pytest.approx(-50.0 - float(p.gain_db(0.0)[0]))
    assert online.correct(float("nan"), -50.0) == -50.0


def test_pattern_round_trips_and_bad_files_are_refused():
    p = fit_pattern(np.linspace(0, 720, 200), _true().gain_db(np.linspace(0, 720, 200))).pattern
    q = HeadingPattern.from_dict(p.to_dict())
    np.testing.assert_allclose(q.coefficients, p.coefficients)
    with pytest.raises(AntennaError, match="even number"):
        HeadingPattern.from_dict({"coefficients_db": [1.0, 2.0, 3.0]})
    with pytest.raises(AntennaError, match="coefficients_db"):
        HeadingPattern.from_dict({"coefficients": [1.0, 2.0]})
