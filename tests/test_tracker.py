"""The forward filter over bins, its calibration, and the metrics that check it."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from host.estimation.motion_prior import (
    diffusion_from_track,
    diffusion_kernel,
    max_speed_from_track,
    motion_kernel,
    walk_kernel,
)
from host.estimation.tracker import (
    BinTracker,
    FilterState,
    MotionModel,
    TrackSettings,
    blur_matrix,
    likelihood,
    posterior_summary,
    predict,
    stated_summary,
    track_sequence,
    update,
)
from host.learning.calibration import (
    FoldEvidence,
    choose_tracking,
    cross_fit,
    temper,
    window_nll,
)
from host.learning.dataset import DistanceBins
from host.learning.metrics import WindowErrors, expected_calibration_error, summarise_errors

EDGES = np.linspace(1.0, 3.0, 31)
CENTRES = (EDGES[:-1] + EDGES[1:]) / 2
WIDTH = EDGES[1] - EDGES[0]


def _walk(n: int, tick: float, speed: float, seed: int = 0) -> np.ndarray:
    """A robot sweeping back and forth across the range at `speed`."""
    t = np.arange(n) * tick
    phase = (t * speed) % 3.6
    return 1.1 + np.where(phase < 1.8, phase, 3.6 - phase)


def _noisy_evidence(truth: np.ndarray, sd_m: float, seed: int = 0) -> np.ndarray:
    """Each window's probabilities: a Gaussian of sd_m around a noisy reading of the truth."""
    rng = np.random.default_rng(seed)
    reading = truth + rng.normal(0, sd_m, len(truth))
    logp = -0.5 * ((CENTRES[None, :] - reading[:, None]) / sd_m) ** 2
    p = np.exp(logp - logp.max(axis=1, keepdims=True))
    return p / p.sum(axis=1, keepdims=True)


def test_motion_kernel_is_stochastic_and_reaches_as_far_as_the_speed_allows() -> None:
    k = motion_kernel(reach_bins=2.0, n_bins=30, floor=0.0)
    assert np.allclose(k.sum(axis=0), 1.0)
    assert k[15, 15] == k.max(axis=0)[15]  # staying put is the likeliest
    assert k[17, 15] > 0 and k[18, 15] == 0  # 2 bins of reach (a bin's position inside)
    wide = motion_kernel(reach_bins=6.0, n_bins=30, floor=0.0)
    assert wide[21, 15] > 0 and wide[15, 15] < k[15, 15]
    floored = motion_kernel(reach_bins=0.0, n_bins=30)
    assert floored.min() > 0  # a wrong lock can always be left


def test_filter_beats_the_window_estimate_on_a_moving_target() -> None:
    tick, speed = 0.12, 0.3
    truth = _walk(3000, tick, speed)
    probs = _noisy_evidence(truth, sd_m=0.35)
    t = np.arange(len(truth)) * tick
    raw = posterior_summary(probs, EDGES, 0.8).distance_m
    raw_mae = np.mean(np.abs(raw - truth))
    maes = {}
    for v in (speed * 1.2, speed * 3):
        post = track_sequence(probs, t, EDGES, TrackSettings(max_speed_mps=v))
        tracked = posterior_summary(post, EDGES, 0.8).distance_m
        maes[v] = np.mean(np.abs(tracked - truth))
    # The box prior (a random walk too) lags a target that keeps its heading: at the true top speed
    # it gains little, with headroom it averages the noise away (docs/evaluation.md).
    assert maes[speed * 1.2] < raw_mae
    assert maes[speed * 3] < 0.75 * raw_mae
    # It follows the sweeps rather than sitting in the middle.
    assert np.percentile(tracked, 95) - np.percentile(tracked, 5) > 0.8 * (
        np.percentile(truth, 95) - np.percentile(truth, 5))


def test_the_walk_composes_at_any_step() -> None:
    # k steps of dt are one step of k·dt, whatever dt: the same 10 s spread at 50 ms
    # ticks, 0.12 s rows and 1 s rows, and it is sqrt(10 q) (far from both ends).
    q = 0.005
    rate = q / WIDTH**2
    ten = walk_kernel(rate, 10.0, 30, jump_rate_ps=0.0)
    for dt in (0.05, 0.12, 1.0):
        steps = int(round(10.0 / dt))
        composed = np.linalg.matrix_power(walk_kernel(rate, dt, 30, jump_rate_ps=0.0), steps)
        assert np.abs(composed - walk_kernel(rate, steps * dt, 30, jump_rate_ps=0.0)).max() < 1e-9
    start = np.zeros(30)
    start[15] = 1.0
    var = float(np.sum((np.arange(30) - 15) ** 2 * (ten @ start))) * WIDTH**2
    assert var == pytest.approx(10 * q, rel=0.02)
    assert np.allclose(ten.sum(axis=0), 1.0) and np.allclose(ten, ten.T)
    jumpy = walk_kernel(rate, 0.05, 30)
    assert jumpy.min() > 0  # a wrong lock can always be left
    # the jumps are a rate too: twenty 50 ms steps move as much mass far away as one 1 s step
    far = lambda k: float(k[25:, 5].sum())  # noqa: E731
    assert far(np.linalg.matrix_power(jumpy, 20)) == pytest.approx(far(walk_kernel(rate, 1.0, 30)))


def test_smeared_prior_composes_only_when_a_step_spans_bins() -> None:
    # The 2026-12-20 files' walk: two steps of dt spread a point mass as one step of 2 dt
    # while the Gaussian spans several bins; far below a bin the bin smear dominates and
    # it does not (more, shorter steps spread further), which is why the composing walk
    # was tried.
    q, width = 90 * WIDTH**2, WIDTH  # 3 bins in 0.1 s: far from both ends and the grid
    one = diffusion_kernel(np.sqrt(q * 0.1) / width, 30, floor=0.0)
    half = diffusion_kernel(np.sqrt(q * 0.05) / width, 30, floor=0.0)
    start = np.zeros(30)
    start[15] = 1.0
    var = [float(np.sum((np.arange(30) - 15) ** 2 * p)) for p in (one @ start,
                                                                 half @ (half @ start))]
    assert var[0] == pytest.approx(9.0, rel=0.05)
    assert var[1] == pytest.approx(var[0], rel=0.05)
    small = [diffusion_kernel(0.1 / np.sqrt(n), 30, floor=0.0) for n in (1, 4)]
    spread = []
    for kernel, n in zip(small, (1, 4), strict=True):
        p = start
        for _ in range(n):
            p = kernel @ p
        spread.append(float(np.sum((np.arange(30) - 15) ** 2 * p)))
    assert spread[1] > 1.5 * spread[0]  # four quarter-steps spread more than one step
    assert np.allclose(one.sum(axis=0), 1.0)
    # the diffusion measured on a track: a sweep at v m/s has (v·10 s)² / 10 s
    t = np.arange(20000) * 0.05
    d = _walk(20000, 0.05, 0.02)  # 2 cm/s: 20 cm in 10 s, no turn in most windows
    assert diffusion_from_track(t, d) == pytest.approx(0.2**2 / 10, rel=0.15)


@pytest.mark.parametrize("kind", ["diffusion_m2ps", "walk_m2ps"])
def test_walk_prior_keeps_up_with_a_target_the_box_prior_lags(kind: str) -> None:
    # both walks, the smeared one (shipped) and the composing one
    tick, speed = 0.05, 0.1
    truth = _walk(6000, tick, speed)
    probs = _noisy_evidence(truth, sd_m=0.35) ** (1 / 20)  # weak, as tempered evidence is
    t = np.arange(len(truth)) * tick
    box = posterior_summary(track_sequence(probs, t, EDGES, TrackSettings(
        max_speed_mps=speed)), EDGES, 0.8).distance_m
    walk = posterior_summary(track_sequence(probs, t, EDGES, TrackSettings(
        **{kind: diffusion_from_track(t, truth)})), EDGES, 0.8).distance_m
    assert np.mean(np.abs(walk - truth)) < 0.8 * np.mean(np.abs(box - truth))


@pytest.mark.parametrize("settings", [TrackSettings(diffusion_m2ps=0.01),
                                      TrackSettings(walk_m2ps=0.01),
                                      TrackSettings(max_speed_mps=0.2)])
def test_the_offline_filter_gives_the_live_filters_bits(settings: TrackSettings) -> None:
    # track_sequence (calibration, evaluation) against BinTracker.update (host.infer),
    # step for step: segments of unequal length, several temperatures, irregular steps
    # and steps on a half millisecond, where Python's round() and numpy's differ.
    rng = np.random.default_rng(4)
    n = 600
    probs = rng.dirichlet(np.full(30, 0.3), n)
    t = np.cumsum(rng.choice([0.05, 0.12, 0.013, 1.0], n))
    t[-200:] = np.arange(200) * 0.0125  # the last segment at 80 Hz: some steps on the tie
    segment = np.repeat([0, 1, 2], n // 3)
    segment[150:157] = 5  # segments of unequal length, run side by side offline
    segment[157] = 6  # one window alone
    segment[158:170] = 0  # a value seen before starts a new segment all the same
    temps = np.array([1.0, 7.0, 100.0])
    offline = track_sequence(probs, t, EDGES, settings, segment, temperatures=temps)
    live = BinTracker(EDGES, settings)
    rows = np.arange(len(temps))
    for i in range(n):
        if i and segment[i] != segment[i - 1]:
            live.reset()
        expected = live.update(float(t[i]), rows, np.broadcast_to(probs[i], (3, 30)), temps)
        assert np.array_equal(offline[:, i], expected), i


def test_predict_moves_each_row_by_its_own_step_and_update_is_bayes_rule() -> None:
    settings = TrackSettings(diffusion_m2ps=0.02)
    motion = MotionModel(EDGES, settings)
    rng = np.random.default_rng(7)
    belief = rng.dirichlet(np.ones(30), 3)
    state = FilterState(belief.copy(), np.array([0.0, 0.5, np.nan]))  # row 2: no step yet
    prior = predict(state, 1.0, motion)
    assert np.array_equal(state.belief, belief)  # pure: the input state is unchanged
    assert np.allclose(prior.belief[0], motion.kernel(1.0) @ belief[0])
    assert np.allclose(prior.belief[1], motion.kernel(0.5) @ belief[1])
    assert np.array_equal(prior.belief[2], motion.start)  # a first step starts from the prior
    assert np.array_equal(prior.t_s, np.full(3, 1.0)) and prior.started.all()
    # a longer step spreads further (the walk's variance grows with Δt)
    spread = [np.sum(p * (np.arange(30) - np.sum(p * np.arange(30))) ** 2)
              for p in (predict(FilterState(np.eye(30)[[15]], np.zeros(1)), dt, motion).belief[0]
                        for dt in (0.1, 1.0, 10.0))]
    assert spread[0] < spread[1] < spread[2]
    evidence = rng.dirichlet(np.ones(30), 3)
    lik = likelihood(evidence, np.array([1.0, 2.0, 4.0]))
    assert np.allclose(lik[1], np.maximum(evidence[1], 1e-12) ** 0.5)
    post = update(prior, lik)
    expected = prior.belief * lik
    assert np.allclose(post.belief, expected / expected.sum(axis=1, keepdims=True))
    assert np.allclose(post.belief.sum(axis=1), 1.0)
    assert np.array_equal(post.t_s, prior.t_s)


@pytest.mark.parametrize("settings", [TrackSettings(diffusion_m2ps=0.01),
                                      TrackSettings(walk_m2ps=0.01),
                                      TrackSettings(max_speed_mps=0.2, temperature=3.0)])
def test_the_tracker_is_the_pure_steps_bit_for_bit(settings: TrackSettings) -> None:
    # BinTracker (host.infer) against predict / update on a FilterState kept by hand:
    # targets that join late, skip ticks, share or not a Δt, get their own temperature
    # or are reset.
    rng = np.random.default_rng(11)
    tracker = BinTracker(EDGES, settings)
    motion = MotionModel(EDGES, settings)
    state = FilterState.initial(0, motion.start)
    t = 0.0
    for i in range(400):
        t += float(rng.choice([0.05, 0.0125, 0.12, 1.0]))
        rows = np.sort(rng.choice(6, size=int(rng.integers(1, 5)), replace=False))
        evidence = rng.dirichlet(np.full(30, 0.4), len(rows))
        temps = None if i % 3 else rng.uniform(1.0, 60.0, len(rows))
        got = tracker.update(t, rows, evidence, temps)
        state = state.grown(int(rows.max()) + 1, motion.start)
        part = predict(state.take(rows), t, motion)
        part = update(part, likelihood(evidence, settings.temperature if temps is None
                                       else temps))
        state = state.put(rows, part)
        assert np.array_equal(got, part.belief), i
        assert np.array_equal(tracker.post, state.belief), i
        if i % 97 == 50:
            tracker.reset(rows[:1])
            state = state.put(rows[:1], FilterState.initial(1, motion.start))


@pytest.mark.slow
def test_targets_are_filtered_independently_and_alike() -> None:
    truth = _walk(400, 0.12, 0.3)
    a, b = _noisy_evidence(truth, 0.3, seed=1), _noisy_evidence(truth[::-1], 0.3, seed=2)
    settings = TrackSettings(max_speed_mps=0.4)
    both = BinTracker(EDGES, settings)
    single_a, single_b = BinTracker(EDGES, settings), BinTracker(EDGES, settings)
    for i in range(len(truth)):
        est = both.step(i * 0.12, np.array([0, 1]), np.stack([a[i], b[i]]))
        ea = single_a.step(i * 0.12, np.array([0]), a[i:i + 1])
        eb = single_b.step(i * 0.12, np.array([0]), b[i:i + 1])
        assert est.distance_m[0] == pytest.approx(ea.distance_m[0])
        assert est.distance_m[1] == pytest.approx(eb.distance_m[0])
    # A target that joins late starts from the prior, the others are untouched.
    before = both.post[:2].copy()
    both.step(len(truth) * 0.12, np.array([2]), a[:1])
    assert np.array_equal(both.post[:2], before) and len(both.post) == 3


def test_summary_interval_holds_the_median_and_the_stated_mass() -> None:
    post = np.zeros((1, 30))
    post[0, 10:20] = 0.1  # uniform over bins 10..19
    s = posterior_summary(post, EDGES, 0.8)
    assert s.distance_m[0] == pytest.approx(EDGES[15])
    assert s.lo_m[0] == pytest.approx(EDGES[11]) and s.hi_m[0] == pytest.approx(EDGES[19])
    assert s.probability[0] == pytest.approx(0.1)
    wide = stated_summary(post, EDGES, TrackSettings(output_spread_m=3 * WIDTH))
    assert wide.distance_m[0] == pytest.approx(s.distance_m[0])  # estimate unchanged
    assert wide.lo_m[0] < s.lo_m[0] and wide.hi_m[0] > s.hi_m[0]
    blur = blur_matrix(30, 2.0)
    assert np.allclose(blur.sum(axis=0), 1.0) and blur[0, 0] > blur[1, 0]  # end keeps mass


def test_speed_from_the_track_is_the_robots_not_the_cameras_jitter() -> None:
    t = np.arange(5000) * 0.12
    d = _walk(5000, 0.12, 0.25) + np.random.default_rng(0).normal(0, 0.01, 5000)
    assert max_speed_from_track(t, d) == pytest.approx(0.25, rel=0.25)


def test_temperature_fitted_on_held_out_folds_makes_an_overconfident_model_honest() -> None:
    truth = _walk(6000, 0.12, 0.3)
    t = np.arange(len(truth)) * 0.12
    # Says sd 0.1 m while its readings are off by 0.3 m: overconfident.
    rng = np.random.default_rng(3)
    reading = truth + rng.normal(0, 0.3, len(truth))
    logp = -0.5 * ((CENTRES[None, :] - reading[:, None]) / 0.1) ** 2
    p = np.exp(logp - logp.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    folds = [FoldEvidence(p[i::3], truth[i::3], t[i::3], np.zeros(2000), EDGES)
             for i in range(3)]
    per_fold, shipped = cross_fit([window_nll(f) for f in folds])
    assert shipped > 3 and all(x > 3 for x in per_fold)
    bins = DistanceBins(EDGES)

    def coverage(probs: np.ndarray) -> float:
        s = posterior_summary(probs, EDGES, 0.8)
        return float(np.mean((truth >= s.lo_m) & (truth <= s.hi_m)))

    assert coverage(p) < 0.5
    assert coverage(temper(p, shipped)) == pytest.approx(0.8, abs=0.07)
    # ECE says the same: large before, small after.
    chosen = bins.label(posterior_summary(p, EDGES, 0.8).distance_m)
    hit = chosen == bins.label(truth)
    before = expected_calibration_error(p[np.arange(len(p)), chosen], hit)
    q = temper(p, shipped)
    after = expected_calibration_error(q[np.arange(len(q)), chosen], hit)
    assert before > 0.2 and after < 0.08


def _drifting_evidence(truth: np.ndarray, sd_m: float, seed: int) -> np.ndarray:
    """Window probabilities that say sd 0.05 m around a reading whose error drifts
    slowly (sd_m, correlated over ~20 windows): like overlapping windows' evidence."""
    rng = np.random.default_rng(seed)
    err = np.convolve(rng.normal(0, 1, len(truth) + 19), np.ones(20) / np.sqrt(20), "valid")
    reading = truth + sd_m * err
    logp = -0.5 * ((CENTRES[None, :] - reading[:, None]) / 0.05) ** 2
    p = np.exp(logp - logp.max(axis=1, keepdims=True))
    return p / p.sum(axis=1, keepdims=True)


def test_tracking_choice_on_held_out_folds_picks_the_better_evidence_and_states_80pc() -> None:
    n, tick = 1200, 0.5
    truth = _walk(n, tick, 0.02)
    t = np.arange(n) * tick
    good, bad = _drifting_evidence(truth, 0.15, 1), _drifting_evidence(truth, 0.5, 2)
    blocks = np.array_split(np.arange(n), 4)
    folds = [[FoldEvidence(p[b], truth[b], t[b], np.zeros(len(b)), EDGES) for p in (bad, good)]
             for b in blocks]
    per_fold, shipped, posts = choose_tracking(folds, [TrackSettings(max_speed_mps=0.05)] * 4, 0.8)
    assert shipped.weight == 1 and all(c.weight == 1 for c in per_fold)  # the better one
    # correlated evidence: the filter needs an exponent far above one window's
    assert shipped.temperature > 3
    assert len(posts) == 4 and posts[0].shape == (len(blocks[0]), len(CENTRES))
    hits = 0
    for k, (c, b) in enumerate(zip(per_fold, blocks, strict=True)):
        s = stated_summary(posts[k], EDGES, TrackSettings(output_spread_m=c.spread_bins * WIDTH))
        hits += np.sum((truth[b] >= s.lo_m) & (truth[b] <= s.hi_m))
    assert hits / n == pytest.approx(0.8, abs=0.1)


@pytest.mark.slow
def test_a_walk_measured_too_tight_is_loosened_on_held_out_folds(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # The robot moves at 10 cm/s but the training tracks said a tenth of its q: the
    # held-out folds choose a looser walk; with no walk (the box) there is nothing to loosen.
    n, tick = 2400, 0.25
    truth = _walk(n, tick, 0.1)
    t = np.arange(n) * tick
    evidence = _drifting_evidence(truth, 0.1, 3)
    blocks = np.array_split(np.arange(n), 4)
    folds = [[FoldEvidence(evidence[b], truth[b], t[b], np.zeros(len(b)), EDGES)]
             for b in blocks]
    measured = diffusion_from_track(t, truth)
    tight = [TrackSettings(walk_m2ps=measured / 10)] * 4
    per_fold, shipped, _ = choose_tracking(folds, tight, 0.8)
    assert shipped.looseness >= 4 and all(c.looseness >= 4 for c in per_fold)
    # a prior without a walk is filtered once per fold, not once per looseness
    import host.learning.calibration as calibration

    passes = []

    def counted(*args: object, **kwargs: object) -> np.ndarray:
        passes.append(kwargs.get("temperatures") is not None)
        return track_sequence(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(calibration, "track_sequence", counted)
    _, box, _ = choose_tracking(folds, [TrackSettings(max_speed_mps=0.1)] * 4, 0.8)
    assert box.looseness == 1.0 and sum(passes) == 4


def test_metrics_carry_coverage_and_ece_with_intervals_only_when_stated() -> None:
    bins = DistanceBins(EDGES)
    y = np.linspace(1.2, 2.8, 500)
    plain = summarise_errors(WindowErrors.of(y, y + 0.05, bins), n_boot=50)
    assert plain.interval_coverage is None and plain.ece is None
    stated = WindowErrors.of(y, y + 0.05, bins, lo_m=y - 0.1, hi_m=y + 0.01,
                             confidence=np.full(500, 0.3), interval=0.8)
    r = summarise_errors(stated, n_boot=50)
    assert r.interval_coverage.value == 1.0 and r.interval == 0.8
    assert r.ece.lo <= r.ece.value <= r.ece.hi
    mixed = WindowErrors.concat([stated, WindowErrors.of(y, y, bins)])
    assert summarise_errors(mixed, n_boot=20).interval_coverage is None  # not all stated


def test_the_box_and_the_composing_walk_are_settings() -> None:
    from host.core.errors import InputError
    from host.learning.config import TrainConfig
    from host.learning.motion import motion_metadata, track_motion
    from host.runtime.track_settings import track_settings

    box = TrainConfig.from_dict({"motion_prior": "box", "max_speed_mps": 0.2, "track": True})
    walk = TrainConfig.from_dict({"diffusion_m2ps": 0.004, "track": True})
    with pytest.raises(InputError, match="unknown motion_prior 'boxy'"):
        TrainConfig.from_dict({"motion_prior": "boxy"})
    # with both set explicitly nothing is measured: the windows are not looked at
    assert track_motion(box, None, None).diffusion_m2ps == 0.0
    assert track_motion(box, None, None).walk_m2ps == 0.0
    assert track_motion(box, None, None).max_speed_mps == 0.2
    walk.max_speed_mps = 0.1
    assert track_motion(walk, None, None).diffusion_m2ps == 0.004  # the smeared walk
    composing = TrainConfig.from_dict({"diffusion_m2ps": 0.004, "max_speed_mps": 0.1,
                                       "motion_prior": "composing-walk", "track": True})
    motion = track_motion(composing, None, None)
    assert motion.walk_m2ps == 0.004 and motion.diffusion_m2ps == 0.0
    # its metadata: the walk the filter runs, the measured q and the looseness chosen
    assert motion_metadata(motion, 4.0) == {"max_speed_mps": 0.1, "walk_m2ps": 0.016,
                                             "walk_measured_m2ps": 0.004,
                                             "walk_looseness": 4.0,
                                             "walk_jump_rate_ps": motion.jump_rate_ps}
    stored = motion_metadata(replace(motion, jump_rate_ps=0.03), 4.0)
    read, _ = track_settings(SimpleNamespace(tracking=stored))  # what track_settings reads
    assert read.walk_m2ps == 0.016 and read.jump_rate_ps == 0.03


def test_the_median_and_interval_ends_invert_the_piecewise_linear_cdf() -> None:
    """posterior_summary's three quantiles, taken in one pass, are where the CDF that is
    linear within each bin reaches 0.5 and the interval's tails (np.interp inverting
    it), for one row and for many, and its chosen bin holds the median."""
    rng = np.random.default_rng(7)
    edges = np.asarray(EDGES, dtype=np.float64)
    for k in (1, 3, 200):
        post = rng.dirichlet(np.full(len(edges) - 1, 0.7), size=k)
        for interval in (0.5, 0.8, 0.95):
            s = posterior_summary(post, edges, interval)
            tail = (1 - interval) / 2
            for row in range(k):
                cdf = np.concatenate([[0.0], np.cumsum(post[row]) / post[row].sum()])
                want = np.interp([0.5, tail, 1 - tail], cdf, edges)
                assert np.allclose([s.distance_m[row], s.lo_m[row], s.hi_m[row]], want,
                                   atol=1e-12)
                assert edges[s.bin[row]] <= s.distance_m[row] <= edges[s.bin[row] + 1]


@pytest.mark.parametrize("spread_bins", [0.0, 0.5, 3.0])
def test_the_stated_summary_in_one_pass_is_the_two_summaries_bit_for_bit(
        spread_bins: float) -> None:
    """stated_summary takes the posterior's summary and its widened copy's in one stacked
    pass; row by row that is the same arithmetic as the two separate calls a caller with
    its own summary makes (the calibration's grid), for one target and for many."""
    rng = np.random.default_rng(11)
    settings = TrackSettings(output_spread_m=spread_bins * WIDTH)
    for k in (1, 4, 300):
        post = rng.dirichlet(np.full(30, 0.3), size=k)
        joint = stated_summary(post, EDGES, settings)
        apart = stated_summary(post, EDGES, settings,
                               own=posterior_summary(post, EDGES, settings.interval))
        for field in ("distance_m", "lo_m", "hi_m", "probability", "bin"):
            a, b = getattr(joint, field), getattr(apart, field)
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), field
