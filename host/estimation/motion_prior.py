"""The forward filter's motion priors: their transition kernels and their parameters.

The filter (host.estimation.tracker) carries each target's distribution over the
distance bins through one of three priors (MOTION_PRIORS) between steps: the smeared
random walk (`diffusion_kernel`), the composing walk (`walk_kernel`, exp(Δt·G), so
steps compose exactly) and the box of a maximum speed (`motion_kernel`). Each kernel is
column-stochastic, P[j, i] = P(bin j now | bin i before), with the target uniform
within its bin. `max_speed_from_track` and `diffusion_from_track` measure a prior's
parameter from a (filtered) camera track, as training stores it in a model's metadata.
They live apart from the filter because training measures them without running it.
docs/architecture.md ("The forward filter") gives the reasoning behind each.
"""

from __future__ import annotations

import functools

import numpy as np

DEFAULT_MAX_SPEED_MPS = 0.5  # when a model carries no speed from its training data
# Per-step probability of a jump anywhere (recovery from a wrong lock), for the box and
# the smeared walk; per step, so more steps a second give more chances to jump.
DEFAULT_FLOOR = 1e-3
# The composing walk's jumps are a rate instead, one in 200 s (chosen on held-out
# folds: docs/evaluation.md).
DEFAULT_JUMP_RATE_PS = 0.005
SPEED_QUANTILE = 99.0
SPEED_HORIZON_S = 1.0  # speeds measured over about a second: camera jitter averages out
# The diffusion is matched over the filter's memory at its fitted evidence temperatures,
# a few seconds of ticks (docs/architecture.md, "The forward filter").
DIFFUSION_HORIZON_S = 10.0


def _displacements(t_s: np.ndarray, distance_m: np.ndarray, horizon_s: float,
                   short_track_one_row: bool) -> tuple[np.ndarray, np.ndarray] | None:
    """(Δd, Δt) between rows about `horizon_s` apart on a (filtered) camera track's finite
    rows, the pairs with Δt > 0 only; None when it cannot tell: fewer than 3 rows, no
    pair moving forward in time, or a track no longer than the horizon (which, with
    `short_track_one_row`, is measured from row to row instead)."""
    t, d = np.asarray(t_s, float), np.asarray(distance_m, float)
    ok = np.isfinite(t) & np.isfinite(d)
    t, d = t[ok], d[ok]
    if len(t) < 3:
        return None
    tick = float(np.median(np.diff(t)))
    lag = max(1, int(round(horizon_s / max(tick, 1e-6))))
    if len(t) <= lag:
        if not short_track_one_row:
            return None
        lag = 1
    dt = t[lag:] - t[:-lag]
    good = dt > 0
    if not good.any():
        return None
    return (d[lag:] - d[:-lag])[good], dt[good]


def max_speed_from_track(t_s: np.ndarray, distance_m: np.ndarray,
                         horizon_s: float = SPEED_HORIZON_S,
                         quantile: float = SPEED_QUANTILE) -> float:
    """The 99th percentile of |Δd|/Δt over about a second of a (filtered) camera track."""
    steps = _displacements(t_s, distance_m, horizon_s, short_track_one_row=True)
    if steps is None:
        return DEFAULT_MAX_SPEED_MPS
    dd, dt = steps
    return float(max(np.percentile(np.abs(dd) / dt, quantile), 1e-3))


def diffusion_from_track(t_s: np.ndarray, distance_m: np.ndarray,
                         horizon_s: float = DIFFUSION_HORIZON_S) -> float:
    """Mean squared displacement over `horizon_s`, per second (m²/s), of a (filtered)
    camera track; 0 when the track is too short to tell."""
    steps = _displacements(t_s, distance_m, horizon_s, short_track_one_row=False)
    if steps is None:
        return 0.0
    dd, dt = steps
    return float(np.mean(dd ** 2 / dt))


def _bin_smeared(k: np.ndarray, u: np.ndarray, w: np.ndarray | None, n_bins: int,
                 floor: float) -> np.ndarray:
    """The column-stochastic kernel of displacements u (bins) with weights w (None: all
    equal), each smeared by the triangle of two unit boxes (the target uniform within
    its bin)."""
    tri = np.clip(1.0 - np.abs(k[:, None] - u[None, :]), 0.0, None)
    weights = tri.mean(axis=1) if w is None else (tri * w).sum(axis=1)
    shift = np.arange(n_bins)[:, None] - np.arange(n_bins)[None, :]  # j - i
    p = weights[shift + n_bins - 1]
    p /= p.sum(axis=0, keepdims=True)
    return (1.0 - floor) * p + floor / n_bins


def diffusion_kernel(spread_bins: float, n_bins: int, floor: float = DEFAULT_FLOOR
                     ) -> np.ndarray:
    """(n_bins, n_bins) P[j, i] for a Gaussian displacement of std spread_bins, smeared
    by the bin (see the module's note: for spreads far below a bin the smear dominates)."""
    k = np.arange(-(n_bins - 1), n_bins)
    s = float(spread_bins) if np.isfinite(spread_bins) else 0.0
    s = max(s, 0.0)
    if s < 1e-3:
        return _bin_smeared(k, np.zeros(1), None, n_bins, floor)
    u = np.linspace(-5.0 * s, 5.0 * s, 401)
    w = np.exp(-0.5 * (u / s) ** 2)
    return _bin_smeared(k, u, w / w.sum(), n_bins, floor)


@functools.lru_cache(maxsize=8)
def _walk_modes(rate_bins2ps: float, jump_rate_ps: float, n_bins: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decomposition of the walk's generator G (symmetric: every bin sends rate/2
    per second to each neighbour, reflected at the ends, so the variance grows by
    `rate` bins² per second; plus jumps to every bin alike at `jump_rate_ps`)."""
    g = np.zeros((n_bins, n_bins))
    i = np.arange(n_bins - 1)
    g[i, i + 1] = g[i + 1, i] = rate_bins2ps / 2
    g += jump_rate_ps / n_bins
    g[np.diag_indices(n_bins)] = 0.0
    g[np.diag_indices(n_bins)] = -g.sum(axis=0)
    values, vectors = np.linalg.eigh(g)
    values.setflags(write=False)  # cached: shared by every caller
    vectors.setflags(write=False)
    return values, vectors


def walk_kernel(rate_bins2ps: float, dt_s: float, n_bins: int,
                jump_rate_ps: float = DEFAULT_JUMP_RATE_PS) -> np.ndarray:
    """(n_bins, n_bins) P[j, i] = exp(Δt·G)[j, i] of the composing walk (module note):
    walk_kernel(r, a) @ walk_kernel(r, b) equals walk_kernel(r, a + b)."""
    values, vectors = _walk_modes(round(max(float(rate_bins2ps), 0.0), 12),
                                  max(float(jump_rate_ps), 0.0), n_bins)
    p = (vectors * np.exp(max(float(dt_s), 0.0) * values)) @ vectors.T
    p = np.clip(p, 0.0, None)  # rounding leaves ~1e-17 negatives far from the diagonal
    return p / p.sum(axis=0, keepdims=True)


def motion_kernel(reach_bins: float, n_bins: int, floor: float = DEFAULT_FLOOR) -> np.ndarray:
    """(n_bins, n_bins) column-stochastic transition: P[j, i] = P(bin j now | bin i before).

    The displacement is uniform in ±reach (bins); the target is uniform within its bin
    before and after, so a shift of k bins has weight E[tri(k − u)], u ~ U(−reach, reach),
    with tri the triangle of two unit boxes. Truncated at the ends and renormalised.
    """
    reach = max(float(reach_bins), 0.0)
    k = np.arange(-(n_bins - 1), n_bins)
    u = np.linspace(-reach, reach, 201) if reach > 0 else np.zeros(1)
    return _bin_smeared(k, u, None, n_bins, floor)


# The motion priors by name (module note), as training and host.train spell them.
MOTION_PRIORS = ("random-walk", "composing-walk", "box")
