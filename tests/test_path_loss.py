"""The path-loss law as filter evidence (host.estimation.path_loss) and the offline
heading-aware track that steps it as the live estimator does."""

from __future__ import annotations

import numpy as np

from host.estimation.heading_term import HeadingTerm
from host.estimation.heading_track import (
    corrected_column,
    track_heading,
    track_segments_with_path_loss,
    track_with_path_loss,
)
from host.estimation.path_loss import PathLossEvidence, PathLossSettings
from host.estimation.tracker import TrackSettings, posterior_summary, track_sequence

EDGES = np.linspace(0.2, 4.0, 31)
CENTRES = 0.5 * (EDGES[1:] + EDGES[:-1])


def _stream(seconds: float, level: float = -48.0, seed: int = 0):
    """A target driving between 0.8 m and 3.2 m and back (60 s each way), read at 20 Hz
    with 2 dB of noise, and network evidence that knows only roughly where it is (a
    Gaussian over the bins 0.8 m wide, around the truth pulled halfway to the middle: a
    network that learned how little its input says shrinks towards its mean)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 0.05)
    d = 2.0 - 1.2 * np.cos(2 * np.pi * t / 120.0)
    y = level - 20.0 * np.log10(d) + rng.normal(0.0, 2.0, len(t))
    ev = np.exp(-0.5 * ((CENTRES[None, :] - 0.5 * (d[:, None] + 2.0)) / 0.8) ** 2)
    return t, d, y, ev / ev.sum(axis=1, keepdims=True)


def test_the_law_says_nothing_until_warm_then_peaks_at_the_readings_distance():
    law = PathLossEvidence(EDGES, PathLossSettings(warm_s=5.0))
    assert np.all(law.likelihood(0.05, -50.0) == 1.0) and not law.state().warm
    at_2m = np.zeros(len(CENTRES))
    at_2m[np.argmin(np.abs(CENTRES - 2.0))] = 1.0
    for _ in range(200):  # 10 s of readings at 2 m: level -50 + 20 log10 2
        law.learn(0.05, -56.0, at_2m)
    assert law.state().warm
    assert abs(law.level_db - (-56.0 + 20 * np.log10(CENTRES[np.argmax(at_2m)]))) < 1e-6
    full = law.settings.decorrelation_s
    like = law.likelihood(full, -56.0)
    assert CENTRES[int(np.argmax(like))] == CENTRES[np.argmax(at_2m)]
    assert like.max() == 1.0 and like.min() < 1e-3
    # a reading standing for a tenth of the decorrelation time weighs a tenth as much
    assert np.allclose(law.likelihood(0.1 * full, -56.0), like ** 0.1)
    assert law.sigma_db >= law.settings.min_sigma_db


def test_the_law_learned_label_free_sharpens_the_filter_and_keeps_its_interval():
    t, d, y, ev = _stream(600.0)
    settings = TrackSettings(diffusion_m2ps=0.01, temperature=150.0)
    alone = track_with_path_loss(ev, t, np.full(len(t), np.nan), EDGES, settings)
    fused = track_with_path_loss(ev, t, y, EDGES, settings)
    late = t > 120.0
    err = {}
    for name, track in (("alone", alone), ("fused", fused)):
        est = posterior_summary(track.posterior, EDGES, 0.8)
        err[name] = float(np.mean(np.abs(est.distance_m[late] - d[late])))
        covered = (est.lo_m[late] <= d[late]) & (d[late] <= est.hi_m[late])
        assert covered.mean() > 0.6, name
    assert err["fused"] < 0.8 * err["alone"]
    # the level it learned is the stream's, within a dB, with no label
    assert abs(fused.path_loss.level_db - (-48.0)) < 1.0
    # the 2 dB noise plus the posterior's own spread
    assert 2.0 < fused.path_loss.sigma_db < 4.5
    assert not alone.path_loss.state().warm  # no corrected reading: never used


def test_the_corrected_column_learns_each_reading_once_as_live_does():
    t = np.arange(0.0, 120.0, 0.05)
    heading = np.mod(30.0 * t, 360.0)
    rssi = -55.0 + 4.0 * np.cos(np.radians(heading - 40.0))
    heard = np.floor(t / 0.1) * 0.1  # readings at 10 Hz, held over two ticks
    rssi_held = -55.0 + 4.0 * np.cos(np.radians(np.mod(30.0 * heard, 360.0) - 40.0))
    heading[:20] = np.nan
    history: list = []
    term = HeadingTerm()
    out = corrected_column(heard, heading, rssi_held, term, history)
    assert np.isnan(out[:20]).all() and np.isfinite(out[20:]).all()
    assert term.learner.n == len(np.unique(np.round(heard[20:], 6)))
    assert len(history) > 100 and history[-1][1] is term.pattern
    # the learned pattern took most of the 8 dB peak to peak out
    assert np.std(out[-400:]) < 0.3 * np.std(rssi[-400:])


def test_the_pattern_learned_against_the_posterior_is_not_fooled_by_where_it_was_seen():
    """A robot that waits 40 s at the near end facing the access point before turning:
    facing it, it is nearer on average, so the readings alone make g(towards) −
    g(away) look larger than it is by the distance's part. Learned against the filter's
    posterior (track_heading: the EM step), the pattern comes out nearer the truth, as
    far as the network's own reading of the distance (here within about 0.5 m) lets
    the posterior tell distance from g: the law alone would read g as distance."""
    from host.estimation.antenna import HeadingPattern

    rng = np.random.default_rng(5)
    t = np.arange(0.0, 1200.0, 0.05)
    phase = np.mod(t, 160.0)  # 60 s in, 40 s waiting near, 60 s out
    d = np.where(phase < 60, 3.2 - 0.04 * phase, np.where(phase < 100, 0.8,
                                                          0.8 + 0.04 * (phase - 100)))
    heading = np.where(phase < 100, 90.0, 270.0)
    truth = HeadingPattern(np.array([0.0, 3.0]), np.zeros((2, 2)))  # 6 dB peak to peak
    rssi = -48.0 - 20.0 * np.log10(d) + truth.gain_db(heading) + rng.normal(0, 1.5, len(t))
    ev = np.exp(-0.5 * ((CENTRES[None, :] - d[:, None]) / 0.5) ** 2)
    ev /= ev.sum(axis=1, keepdims=True)
    settings = TrackSettings(diffusion_m2ps=0.01, temperature=30.0)
    alone = HeadingTerm()
    corrected_column(t, heading, rssi, alone)
    em = HeadingTerm()
    track = track_heading(t, np.arange(len(t)), ev, t, heading, rssi, EDGES, settings, em)
    assert np.isfinite(track.corrected_dbm).all()
    error = {name: abs(term.pattern.peak_to_peak_db() - 6.0)
             for name, term in (("alone", alone), ("em", em))}
    assert error["alone"] > 2.0 and error["em"] < 0.5 * error["alone"]


def test_a_study_can_learn_the_pattern_against_any_believed_loss():
    """track_heading's believed_loss replaces the posterior's: with 0 the pattern is the
    readings-alone one corrected_column learns, bit for bit, and a loss that differs
    from the posterior's gives a different pattern (the hook is used, not ignored)."""
    rng = np.random.default_rng(9)
    t = np.arange(0.0, 300.0, 0.05)
    d = 2.0 + 0.8 * np.sin(t / 20.0)
    heading = np.mod(t * 6.0, 360.0)
    rssi = -48.0 - 20.0 * np.log10(d) + 3.0 * np.cos(np.radians(heading)) \
        + rng.normal(0, 1.5, len(t))
    ev = np.exp(-0.5 * ((CENTRES[None, :] - d[:, None]) / 0.5) ** 2)
    ev /= ev.sum(axis=1, keepdims=True)
    settings = TrackSettings(diffusion_m2ps=0.01, temperature=30.0)
    alone, zero, em = HeadingTerm(), HeadingTerm(), HeadingTerm()
    corrected_column(t, heading, rssi, alone)
    track_heading(t, np.arange(len(t)), ev, t, heading, rssi, EDGES, settings, zero,
                  believed_loss=lambda row, tracker, law: 0.0)
    track_heading(t, np.arange(len(t)), ev, t, heading, rssi, EDGES, settings, em)
    assert zero.pattern.coefficients.tobytes() == alone.pattern.coefficients.tobytes()
    assert em.pattern.coefficients.tobytes() != alone.pattern.coefficients.tobytes()


def test_each_session_starts_its_own_filter_and_law_and_without_readings_is_the_plain_filter():
    t, _, y, ev = _stream(240.0)
    t2, _, y2, ev2 = _stream(180.0, level=-60.0, seed=1)  # another room level, another mount
    probs, times = np.vstack([ev, ev2]), np.concatenate([t, t2])
    readings, segment = np.concatenate([y, y2]), np.repeat([0, 1], [len(t), len(t2)])
    settings = TrackSettings(diffusion_m2ps=0.01, temperature=150.0)
    got = track_segments_with_path_loss(probs, times, readings, EDGES, settings, segment)
    first = track_with_path_loss(ev, t, y, EDGES, settings)
    second = track_with_path_loss(ev2, t2, y2, EDGES, settings)
    np.testing.assert_array_equal(got, np.vstack([first.posterior, second.posterior]))
    assert abs(second.path_loss.level_db - (-60.0)) < 1.0  # learned afresh, not carried
    # no corrected reading anywhere: the law is silent, and this is the offline filter
    silent = track_segments_with_path_loss(probs, times, np.full(len(times), np.nan), EDGES,
                                           settings, segment)
    np.testing.assert_allclose(silent, track_sequence(probs, times, EDGES, settings, segment),
                               rtol=0, atol=1e-9)
