"""A direction-aware forward filter, for a target whose heading nobody reports.

A robot driving forward turns its antenna with its path: on the authors' lanes it
faces the access point while it approaches and turns its back while it recedes, so
the target's RSSI carries an offset that flips sign with the direction of travel,
about g(towards) − g(away) of the heading pattern. The plain filter reads that offset
as distance. Here the state is (distance bin, direction), direction s = +1
approaching or −1 receding, and the evidence for (bin, s) is the network's reading of
the window with s·δ removed from the target's (running-centred) RSSI:

    RSSI = level − 10 n log10 d + s·δ + noise.

Motion: the smeared random walk of the plain filter, its mean displacement towards the
access point while approaching (away while receding) at the speed the walk's own
diffusion implies over its horizon (√(q / DIFFUSION_HORIZON_S): a robot driving one way
for the horizon covers √(q·H)); the direction flips at `switch_rate_ps`.

δ, the session's approaching/receding offset, is learned label-free: one filter per δ
on a grid (DELTA_GRID_DB, both signs, 0 included: no offset is a candidate), weighed by
how well each predicted the evidence so far (the normalisers of Bayes' rule, with
exponential forgetting over `memory_s`): Bayesian model averaging. The stated
posterior is the mixture's, marginal over direction.

Offline over a recording's window probabilities (`track_directions`); the network is
run once per shift in `shifts_needed`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from host.estimation.motion_prior import DIFFUSION_HORIZON_S, _bin_smeared
from host.estimation.tracker import BinTracker, TrackSettings, _moved, _tempered

# Half the approaching-minus-receding offset, dB (the sign says which reads higher).
DELTA_GRID_DB = (-3.0, -1.5, 0.0, 1.5, 3.0)
DEFAULT_SWITCH_RATE_PS = 1.0 / 60.0
DEFAULT_MEMORY_S = 600.0


@dataclass(frozen=True)
class DirectionSettings:
    deltas_db: tuple[float, ...] = DELTA_GRID_DB
    switch_rate_ps: float = DEFAULT_SWITCH_RATE_PS
    # × the speed the diffusion implies; 0.5 chosen on the tuning sessions (days 3, 12,
    # 13, seeds 900+day: pooled MAE 43.8 cm at 0.5, 43.9 at 1, the plain filter 43.8).
    speed_scale: float = 0.5
    # The δ's weights add score_scale × log(Bayes' normaliser) per window: the tempered
    # evidence's normalisers differ too little between δs to choose among them.
    score_scale: float = 1.0
    memory_s: float = DEFAULT_MEMORY_S


@dataclass(frozen=True)
class DirectionTrack:
    """The filter's outputs per window."""

    posterior: np.ndarray  # (M, B) marginal over direction and δ
    approaching: np.ndarray  # (M,) P(s = +1)
    delta_db: np.ndarray  # (M,) the posterior mean of δ


def shifts_needed(settings: DirectionSettings) -> list[float]:
    """The target-column shifts (dB) the evidence needs: −s·δ for both directions."""
    return sorted({round(-s * d, 6) for d in settings.deltas_db for s in (1.0, -1.0)})


def directional_kernels(spread_bins: float, drift_bins: float, n_bins: int, floor: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """(approaching, receding) column-stochastic kernels P[j, i]: the smeared random walk's
    Gaussian displacement of std spread_bins, its mean −drift_bins (approaching: towards
    the access point, lower bins) or +drift_bins, smeared by the bin."""
    k = np.arange(-(n_bins - 1), n_bins)
    s = max(float(spread_bins), 1e-3)
    u = np.linspace(-5.0 * s, 5.0 * s, 401)
    w = np.exp(-0.5 * (u / s) ** 2)
    w /= w.sum()
    return (_bin_smeared(k, u - drift_bins, w, n_bins, floor),
            _bin_smeared(k, u + drift_bins, w, n_bins, floor))


def track_directions(evidence: Mapping[float, np.ndarray], t_s: np.ndarray,
                     edges_m: np.ndarray, settings: TrackSettings,
                     direction: DirectionSettings | None = None) -> DirectionTrack:
    """Filter one target's windows: `evidence[shift]` the (M, B) network probabilities of
    the windows with `shift` dB added to the target's centred RSSI (every shift in
    shifts_needed), t_s their times (fresh windows only)."""
    d = direction or DirectionSettings()
    deltas = np.asarray(d.deltas_db, dtype=np.float64)
    tracker = BinTracker(edges_m, settings)
    m, b = next(iter(evidence.values())).shape
    inverse_t = 1.0 / settings.temperature
    width = float(np.mean(np.diff(np.asarray(edges_m, dtype=np.float64))))
    q_bins = settings.diffusion_m2ps / width ** 2
    speed_bins = d.speed_scale * math.sqrt(settings.diffusion_m2ps / DIFFUSION_HORIZON_S) / width
    # ev[k, s]: the evidence of δ_k in direction s (0 approaching: shift −δ; 1: +δ)
    keys = [[round(-sign * dk, 6) for sign in (1.0, -1.0)] for dk in deltas]
    post = np.tile(tracker.prior / 2, (len(deltas), 2, 1))  # (D, 2, B)
    log_weight = np.zeros(len(deltas))
    out_post = np.zeros((m, b))
    out_app = np.zeros(m)
    out_delta = np.zeros(m)
    dts = np.round(np.diff(np.asarray(t_s, dtype=np.float64)), 3)
    cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    for i in range(m):
        if i > 0:
            dt = float(dts[i - 1])
            if dt not in cache:
                cache[dt] = directional_kernels(math.sqrt(q_bins * max(dt, 0.0)),
                                                speed_bins * max(dt, 0.0), b, settings.floor)
            k_app, k_rec = cache[dt]
            flip = 1.0 - math.exp(-max(dt, 0.0) * d.switch_rate_ps)
            mixed = np.stack([(1 - flip) * post[:, 0] + flip * post[:, 1],
                              (1 - flip) * post[:, 1] + flip * post[:, 0]], axis=1)
            prior = np.stack([_moved(mixed[:, 0], k_app), _moved(mixed[:, 1], k_rec)], axis=1)
            log_weight *= math.exp(-max(dt, 0.0) / d.memory_s)
        else:
            prior = post
        ev = np.stack([[evidence[keys[k][s]][i] for s in (0, 1)]
                       for k in range(len(deltas))])
        joint = prior * _tempered(ev, inverse_t)
        z = joint.sum(axis=(1, 2))
        log_weight += d.score_scale * np.log(np.maximum(z, 1e-300))
        post = joint / z[:, None, None]
        w = np.exp(log_weight - log_weight.max())
        w /= w.sum()
        out_post[i] = np.einsum("k,ksb->b", w, post)
        out_app[i] = float(np.einsum("k,kb->", w, post[:, 0]))
        out_delta[i] = float(w @ deltas)
    return DirectionTrack(out_post, out_app, out_delta)

