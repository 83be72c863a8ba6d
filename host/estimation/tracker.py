"""A forward (Bayes) filter over the distance bins, on top of any exported model.

A discrete Bayes filter, one per target, vectorised over targets: the state
(`FilterState`) is each target's distribution over the bins; `predict` carries it
through the motion prior's kernel for the Δt since its last step (a target's first
step starts from the prior instead), `update` multiplies it by the likelihood (the
model's bin probabilities raised to 1/T: `likelihood`) and renormalises. Both are pure
functions of the state; `BinTracker` (the live path, host.runtime.estimator) keeps a
state for K targets and runs the two steps on the rows that bring new evidence, and
`track_sequence` (evaluation and calibration) runs the same arithmetic in a leaner loop.
Tests check that the three give the same bits. Three motion priors (their kernels in
host.estimation.motion_prior): the smeared random walk, the composing walk and the box;
`summary` states the median, its interval and its bin's mass. docs/architecture.md
("The forward filter") gives the reasoning behind each part, docs/evaluation.md the
measurements behind the choices.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from host.core.defaults import INTERVAL
from host.estimation.motion_prior import (
    DEFAULT_FLOOR,
    DEFAULT_JUMP_RATE_PS,
    DEFAULT_MAX_SPEED_MPS,
    diffusion_kernel,
    motion_kernel,
    walk_kernel,
)


@dataclass
class TrackSettings:
    """What the tracker needs besides the bins; stored in a model's metadata."""

    max_speed_mps: float = DEFAULT_MAX_SPEED_MPS  # the box prior, where no walk is set
    walk_m2ps: float = 0.0  # > 0: the composing walk's variance per second (m²/s)
    diffusion_m2ps: float = 0.0  # > 0 (and no composing walk): the smeared walk's q (m²/s)
    temperature: float = 1.0  # evidence exponent 1/T (fitted on held-out folds)
    output_spread_m: float = 0.0  # the stated posterior is the state blurred by N(0, s²)
    interval: float = INTERVAL
    floor: float = DEFAULT_FLOOR  # the box's and the smeared walk's per-step jump
    jump_rate_ps: float = DEFAULT_JUMP_RATE_PS  # the composing walk's jumps per second

    @property
    def motion_prior(self) -> str:
        """The prior the filter runs (MOTION_PRIORS): the composing walk where walk_m2ps
        is set, else the smeared walk where diffusion_m2ps is, else the box."""
        if self.walk_m2ps > 0:
            return "composing-walk"
        return "random-walk" if self.diffusion_m2ps > 0 else "box"


@dataclass
class TrackEstimate:
    """Per-target outputs of one step; NaN / -1 where a target had no evidence yet."""

    distance_m: np.ndarray  # (K,) posterior median
    lo_m: np.ndarray  # (K,) lower end of the central interval
    hi_m: np.ndarray  # (K,) upper end
    probability: np.ndarray  # (K,) posterior mass of the bin holding the estimate
    bin: np.ndarray  # (K,) int64

    def take(self, rows: slice | np.ndarray) -> TrackEstimate:
        """The estimates of `rows` alone."""
        return TrackEstimate(self.distance_m[rows], self.lo_m[rows], self.hi_m[rows],
                             self.probability[rows], self.bin[rows])


def posterior_summary(post: np.ndarray, edges_m: np.ndarray,
                      interval: float) -> TrackEstimate:
    """Median, central interval and the chosen bin's mass of (K, B) distributions,
    reading positions within a bin linearly (the CDF is piecewise linear)."""
    post = np.asarray(post, dtype=np.float64)
    edges = np.asarray(edges_m, dtype=np.float64)
    k, n_bins = post.shape
    top = len(edges) - 1  # the last edge's index (n_bins for consistent arguments)
    full = np.empty((k, n_bins + 1))  # the CDF at each edge
    full[:, 0] = 0.0
    cdf = full[:, 1:]
    np.cumsum(post, axis=1, out=cdf)
    cdf /= np.maximum(cdf[:, -1:], 1e-300)
    tail = (1.0 - interval) / 2
    # The median and both interval ends in one pass (K, 3): the same element-wise
    # arithmetic per quantile, a third of the numpy calls (the live tick states this).
    # Clipping by maximum then minimum, in place: np.clip's own checks cost more than
    # the arithmetic at one target (the same values; no NaN reaches here from a CDF).
    q = np.array([0.5, tail, 1.0 - tail])[:, None]  # (3, 1)
    j = (full[None] < q[:, :, None]).sum(axis=2)  # first cdf >= q
    np.minimum(np.maximum(j, 1, out=j), top, out=j)
    rows = np.arange(k)
    c0, c1 = full[rows, j - 1], full[rows, j]  # (3, K)
    frac = np.where(c1 > c0, (q - c0) / np.maximum(c1 - c0, 1e-300), 0.5)
    np.minimum(np.maximum(frac, 0.0, out=frac), 1.0, out=frac)
    below = edges[j - 1]
    median, lo, hi = below + frac * (edges[j] - below)
    chosen = np.searchsorted(edges, median, side="right") - 1
    np.minimum(np.maximum(chosen, 0, out=chosen), top - 1, out=chosen)
    mass = post[rows, chosen] / np.maximum(post.sum(axis=1), 1e-300)
    return TrackEstimate(median, lo, hi, mass, chosen)


def _tempered(evidence: np.ndarray, inverse_temperature: np.ndarray | float) -> np.ndarray:
    """Evidence raised to 1/T (broadcast), floored so that no bin is ruled out."""
    return np.maximum(evidence, 1e-12) ** inverse_temperature


def _moved(post: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """(K, B) posteriors carried through the (B, B) motion kernel. einsum, not @: a BLAS
    call hands a (K, 30) x (30, 30) product to its thread pool, which on a busy 2-core
    CCU costs milliseconds to wake."""
    return np.einsum("ki,ji->kj", post, kernel)


def _weighed(prior: np.ndarray, tempered: np.ndarray) -> np.ndarray:
    """Bayes' rule: the prior times the tempered evidence, renormalised per row."""
    post = prior * tempered
    post /= post.sum(axis=1, keepdims=True)
    return post


@dataclass(frozen=True)
class FilterState:
    """K targets' distributions over the bins, each as of its own last step."""

    belief: np.ndarray  # (K, B) float64, each row sums to 1
    t_s: np.ndarray  # (K,) when each row's belief holds; NaN: no step yet (the prior)

    @classmethod
    def initial(cls, k: int, prior: np.ndarray) -> FilterState:
        """k targets that have had no step: each belief is `prior`."""
        return cls(np.tile(np.asarray(prior, np.float64), (k, 1)), np.full(k, np.nan))

    @property
    def started(self) -> np.ndarray:
        """(K,) bool: the rows that have had a step (their next predict moves them)."""
        return np.isfinite(self.t_s)

    def take(self, rows: np.ndarray) -> FilterState:
        """The state of `rows` alone (copies)."""
        return FilterState(self.belief[rows], self.t_s[rows])

    def put(self, rows: np.ndarray, part: FilterState) -> FilterState:
        """This state with `rows` replaced by `part` (a new state; this one unchanged)."""
        belief, t_s = self.belief.copy(), self.t_s.copy()
        belief[rows], t_s[rows] = part.belief, part.t_s
        return FilterState(belief, t_s)

    def grown(self, k: int, prior: np.ndarray) -> FilterState:
        """At least k rows, the new ones as `initial` makes them."""
        n = len(self.belief)
        if k <= n:
            return self
        extra = FilterState.initial(k - n, prior)
        return FilterState(np.concatenate([self.belief, extra.belief]),
                           np.concatenate([self.t_s, extra.t_s]))


class MotionModel:
    """The motion prior for one set of bins and settings: the distribution a target
    starts from, and the (B, B) column-stochastic kernel P[j, i] = P(bin j at t + Δt |
    bin i at t) for any Δt (cached per millisecond: ticks repeat a few values)."""

    def __init__(self, edges_m: np.ndarray | list[float], settings: TrackSettings,
                 prior: np.ndarray | None = None) -> None:
        edges = np.asarray(edges_m, dtype=np.float64)
        self.settings = settings
        self.n_bins = len(edges) - 1
        width = float(np.mean(np.diff(edges)))
        self._speed_bins = settings.max_speed_mps / width  # bins per second
        self._diffusion_bins = settings.diffusion_m2ps / width**2  # bins² per second
        self._walk_bins = settings.walk_m2ps / width**2  # bins² per second
        self._kernels: dict[int, np.ndarray] = {}
        base = np.ones(self.n_bins) if prior is None else np.asarray(prior, float)
        self.start = base / base.sum()

    def kernel(self, dt_s: float) -> np.ndarray:
        """The kernel for a step of dt_s (rounded to the millisecond; < 0 as 0)."""
        key = int(round(max(dt_s, 0.0) * 1000))
        k = self._kernels.get(key)
        if k is None:
            dt, prior = key / 1000, self.settings.motion_prior
            if prior == "composing-walk":
                k = walk_kernel(self._walk_bins, dt, self.n_bins, self.settings.jump_rate_ps)
            elif prior == "random-walk":
                k = diffusion_kernel(np.sqrt(self._diffusion_bins * dt), self.n_bins,
                                     self.settings.floor)
            else:
                k = motion_kernel(self._speed_bins * dt, self.n_bins, self.settings.floor)
            if len(self._kernels) < 256:
                self._kernels[key] = k
        return k


def likelihood(evidence: np.ndarray, temperature: np.ndarray | float) -> np.ndarray:
    """(K, B) the filter's likelihood from the model's (K, B) bin probabilities: each
    raised to 1/T (`temperature` one for all rows, or one per row), floored so that no
    bin is ruled out."""
    return _tempered(np.asarray(evidence, dtype=np.float64),
                     1.0 / np.reshape(temperature, (-1, 1)))


def predict(state: FilterState, t_s: float, motion: MotionModel) -> FilterState:
    """The prior at t_s: each started row's belief carried through the motion kernel of
    its own Δt (rounded to the millisecond as numpy rounds), a row with no step yet the
    motion model's start. Rows sharing a Δt share one kernel product."""
    started = state.started
    prior = np.where(started[:, None], 0.0, motion.start)
    moving = np.flatnonzero(started)
    if len(moving):
        dt = (t_s - state.t_s[moving]).round(3)
        if (dt == dt[0]).all():  # one Δt, as at every live tick: one product, no unique
            prior[moving] = _moved(state.belief[moving], motion.kernel(float(dt[0])))
        else:
            for value in np.unique(dt):
                pick = moving[dt == value]
                prior[pick] = _moved(state.belief[pick], motion.kernel(float(value)))
    return FilterState(prior, np.full(len(prior), float(t_s)))


def update(state: FilterState, likelihood: np.ndarray) -> FilterState:
    """Bayes' rule: each row's belief times its (K, B) likelihood, renormalised."""
    return FilterState(_weighed(state.belief, likelihood), state.t_s)


class BinTracker:
    """Streaming forward filter for K targets over the same bins: a FilterState, and
    `predict` then `update` on the rows that bring evidence."""

    def __init__(self, edges_m: np.ndarray | list[float], settings: TrackSettings | None = None,
                 prior: np.ndarray | None = None) -> None:
        self.edges = np.asarray(edges_m, dtype=np.float64)
        self.settings = settings or TrackSettings()
        self.n_bins = len(self.edges) - 1
        self.motion = MotionModel(self.edges, self.settings, prior)
        self.prior = self.motion.start
        self.state = FilterState.initial(0, self.prior)

    @property
    def post(self) -> np.ndarray:
        """(K, B) every target's current belief (read only: the state is replaced)."""
        return self.state.belief

    def _kernel(self, dt_s: float) -> np.ndarray:
        return self.motion.kernel(dt_s)

    def resize(self, k: int) -> None:
        """Grow to k targets (new ones start from the prior)."""
        self.state = self.state.grown(k, self.prior)

    def reset(self, rows: np.ndarray | None = None) -> None:
        rows = np.arange(len(self.post)) if rows is None else np.asarray(rows)
        self.state = self.state.put(rows, FilterState.initial(len(rows), self.prior))

    def update(self, t_s: float, rows: np.ndarray, evidence: np.ndarray,
               temperature: np.ndarray | float | None = None,
               extra_likelihood: np.ndarray | None = None) -> np.ndarray:
        """Update targets `rows` with their (len(rows), B) bin probabilities at time t_s;
        returns their posteriors. `temperature` (per row) overrides the settings'.
        `extra_likelihood` (len(rows), B): more evidence, untempered (the path-loss law of a
        heading-corrected reading, host.estimation.path_loss), multiplied in."""
        rows = np.asarray(rows, dtype=np.int64)
        if len(rows) and rows.max() >= len(self.post):
            self.resize(int(rows.max()) + 1)
        temp = self.settings.temperature if temperature is None else temperature
        part = predict(self.state.take(rows), t_s, self.motion)
        weight = likelihood(evidence, temp)
        if extra_likelihood is not None:
            weight = weight * np.asarray(extra_likelihood, dtype=np.float64)
        part = update(part, weight)
        self.state = self.state.put(rows, part)
        return part.belief

    def step(self, t_s: float, rows: np.ndarray, evidence: np.ndarray) -> TrackEstimate:
        """`update`, then each row's median, interval and chosen-bin probability."""
        return self.summary(self.update(t_s, rows, evidence))

    def summary(self, post: np.ndarray) -> TrackEstimate:
        """What is stated for posteriors `post` (stated_summary)."""
        return stated_summary(post, self.edges, self.settings)

    @property
    def width_m(self) -> float:
        return float(np.mean(np.diff(self.edges)))


def stated_summary(post: np.ndarray, edges_m: np.ndarray, settings: TrackSettings,
                   own: TrackEstimate | None = None) -> TrackEstimate:
    """The estimate is the filter's own posterior median; the interval and the chosen
    bin's probability come from the widened posterior (the interval stretched to hold
    the estimate, should the blur move it). `own`: posterior_summary(post, edges_m,
    settings.interval) when the caller already has it (a grid of blurs)."""
    edges = np.asarray(edges_m, dtype=np.float64)
    spread = settings.output_spread_m / float(np.mean(np.diff(edges)))
    if spread <= 0:
        return own if own is not None else posterior_summary(post, edges, settings.interval)
    wide_post = widen(post, spread)
    if own is None:  # both in one pass: row by row the same arithmetic, half the calls
        k = len(post)
        both = posterior_summary(np.concatenate([np.asarray(post, np.float64), wide_post]),
                                 edges, settings.interval)
        own, wide = both.take(slice(0, k)), both.take(slice(k, 2 * k))
    else:
        wide = posterior_summary(wide_post, edges, settings.interval)
    mass = wide_post[np.arange(len(post)), own.bin] / wide_post.sum(axis=1)
    return TrackEstimate(own.distance_m, np.minimum(wide.lo_m, own.distance_m),
                         np.maximum(wide.hi_m, own.distance_m), mass, own.bin)


@functools.lru_cache(maxsize=32)
def blur_matrix(n_bins: int, spread_bins: float) -> np.ndarray:
    """(B, B) column-stochastic Gaussian blur of spread_bins; what would fall beyond an
    end bin stays in it (the bins span the training range: nothing is known beyond)."""
    reach = int(np.ceil(4 * spread_bins)) + n_bins
    k = np.arange(-reach, reach + 1)
    w = np.exp(-0.5 * (k / spread_bins) ** 2)
    w /= w.sum()
    m = np.zeros((n_bins, n_bins))
    for i in range(n_bins):
        np.add.at(m[:, i], np.clip(i + k, 0, n_bins - 1), w)
    m.setflags(write=False)  # cached: shared by every caller
    return m


def widen(post: np.ndarray, spread_bins: float) -> np.ndarray:
    """Distributions over bins blurred by a Gaussian of spread_bins (0: unchanged)."""
    if spread_bins <= 0:
        return post
    return np.einsum("...i,ji->...j", post,
                     blur_matrix(int(post.shape[-1]), round(float(spread_bins), 4)))


def track_sequence(probabilities: np.ndarray, t_s: np.ndarray, edges_m: np.ndarray,
                   settings: TrackSettings, segment: np.ndarray | None = None,
                   prior: np.ndarray | None = None,
                   temperatures: np.ndarray | None = None) -> np.ndarray:
    """Offline: filter one target's (M, B) window probabilities in time order, restarting
    at each new `segment` value (a test block, a session). Returns the filtered (M, B)
    posteriors; with `temperatures` (G,), G filters at once, shape (G, M, B)."""
    probs = np.asarray(probabilities, dtype=np.float64)
    m = len(probs)
    seg = np.zeros(m, dtype=np.int64) if segment is None else np.asarray(segment)
    temps = np.atleast_1d(settings.temperature if temperatures is None else temperatures)
    g = len(temps)
    # BinTracker.update's arithmetic, step for step, without its bookkeeping for targets
    # that join, leave or skip a tick (here all G filters see every window): about a
    # quarter of the time, which the calibration's grid of filters over 150 000 windows
    # needs. Δt rounded as update rounds it (numpy's rounding, which differs from
    # Python's round() on ties such as 0.0125), so the same kernels are used.
    tracker = BinTracker(edges_m, settings, prior)
    dts = np.round(np.diff(np.asarray(t_s, dtype=np.float64)), 3)
    exponent = (1.0 / temps)[None, :, None]
    post = np.zeros((g, m, probs.shape[1]))
    if m == 0:
        return post if temperatures is not None else post[0]
    # The segments are independent filters, so they step side by side: step p takes the
    # p-th window of every segment still running (longest first, so those are a
    # prefix), one (segments x G, B) array a step instead of a step per window. Each
    # row's arithmetic is the one it had alone (row-wise einsum and sums: the same
    # bits, tests/test_tracker.py), in a tenth of the steps for a fold of ten sessions.
    first = segment_starts(seg)
    length = np.diff(np.r_[first, m])
    order = np.argsort(-length, kind="stable")
    first, length = first[order], length[order]
    belief = np.tile(tracker.prior, (len(first) * g, 1))
    live = len(first)
    for p in range(int(length[0])):
        while length[live - 1] <= p:
            live -= 1
        rows = first[:live] + p
        ev = _tempered(probs[rows][:, None, :], exponent).reshape(live * g, -1)
        new = belief if p == 0 else _moved_by_step(belief[:live * g], dts[rows - 1], g,
                                                   tracker)
        belief = _weighed(new, ev)
        post[:, rows] = belief.reshape(live, g, -1).transpose(1, 0, 2)
    return post if temperatures is not None else post[0]


def segment_starts(segment: np.ndarray) -> np.ndarray:
    """Indices where a run of equal `segment` values begins (0 first): where an offline
    filter over several sessions or blocks starts afresh."""
    seg = np.asarray(segment)
    return np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])


def _moved_by_step(belief: np.ndarray, dt_s: np.ndarray, g: int,
                   tracker: BinTracker) -> np.ndarray:
    """(S x G, B) beliefs, G rows per segment, each carried through the motion kernel of
    its segment's step dt_s (S,) (the motion model caches its kernels by step)."""
    if (dt_s == dt_s[0]).all():  # a common tick: one product
        return _moved(belief, tracker._kernel(float(dt_s[0])))
    out = np.empty_like(belief)
    for dt in np.unique(dt_s):
        pick = np.repeat(dt_s == dt, g)
        out[pick] = _moved(belief[pick], tracker._kernel(float(dt)))
    return out
