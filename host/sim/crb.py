"""The Cramér-Rao bound on range from RSSI in the simulated world.

With received power P = P0 − 10 n log10 d + X and X Gaussian with std σ dB,
the Fisher information about d from one reading is (10 n / (σ d ln 10))², so
any unbiased range estimate has
    std(d̂) ≥ (ln 10 / 10) · (σ / n) · d,
shrinking with √K for K independent readings. Readings of a parked robot are
not independent (shadowing and fading do not change while it stands still),
so K counts independent positions, not ticks. σ here is everything in the
simulated link that is not path loss: shadowing, the antenna's heading
dependence, fading, drift, measurement noise, disturbed episodes and integer rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.core.roles import ROLE_REFERENCE, ROLE_TARGET
from host.sim.scenario import RadioParams, Scenario

_FADING_SAMPLES = 200_000
_QUANTISATION_VAR = 1.0 / 12.0  # integer dBm: uniform rounding error


def range_crb_m(distance_m: float | np.ndarray, sigma_db: float, exponent: float,
                samples: int = 1) -> float | np.ndarray:
    """Lower bound on the std (m) of an unbiased range estimate at distance_m."""
    if sigma_db < 0 or exponent <= 0 or samples < 1:
        raise ValueError("need sigma_db >= 0, exponent > 0, samples >= 1")
    return (math.log(10.0) / 10.0) * (sigma_db / exponent) * np.asarray(distance_m) \
        / math.sqrt(samples)


def rician_db_std(k_db: float) -> float:
    """Std of 20 log10 |h| for unit-power Rician fading with factor K (fixed-seed Monte Carlo)."""
    k = 10.0 ** (k_db / 10.0)
    rng = np.random.default_rng(0)
    scatter = (rng.standard_normal(_FADING_SAMPLES)
               + 1j * rng.standard_normal(_FADING_SAMPLES)) / math.sqrt(2.0)
    h = math.sqrt(k / (k + 1.0)) + math.sqrt(1.0 / (k + 1.0)) * scatter
    return float(np.std(20.0 * np.log10(np.abs(h))))


@dataclass(frozen=True)
class SigmaBudget:
    """Variance contributions (dB²) to one link's non-path-loss RSSI variation."""

    shadowing: float
    antenna: float
    fading: float
    drift: float
    measurement: float
    disturbances: float
    quantisation: float

    @property
    def total_db(self) -> float:
        return math.sqrt(self.shadowing + self.antenna + self.fading + self.drift
                         + self.measurement + self.disturbances + self.quantisation)


def target_sigma(r: RadioParams) -> SigmaBudget:
    return SigmaBudget(
        shadowing=r.shadowing_sigma_db**2,
        antenna=r.target_antenna_ripple_db**2,
        fading=rician_db_std(r.rician_k_db) ** 2,
        drift=r.drift_slow_sigma_db**2 + r.drift_fast_sigma_db**2 + r.target_drift_sigma_db**2,
        measurement=r.target_measurement_sigma_db**2,
        disturbances=(min(1.0, r.target_disturbance_rate_hz * r.target_disturbance_mean_s)
                      * r.disturbance_sigma_db**2),
        quantisation=_QUANTISATION_VAR,
    )


def reference_sigma(r: RadioParams) -> SigmaBudget:
    """A fixed link: shadowing and fading are constants of the day, not noise, for
    a model that knows the day; the bound here counts them, as it must for a day it
    has never seen."""
    return SigmaBudget(
        shadowing=r.shadowing_sigma_db**2,
        antenna=0.0,
        fading=rician_db_std(r.rician_k_db) ** 2,
        drift=r.drift_slow_sigma_db**2 + r.drift_fast_sigma_db**2,
        measurement=r.reference_measurement_sigma_db**2,
        disturbances=0.0,
        quantisation=_QUANTISATION_VAR,
    )


@dataclass(frozen=True)
class LinkBound:
    node_id: int
    role: str
    distance_m: float
    sigma_db: float
    crb_m: float


def scenario_bounds(scenario: Scenario, target_distances_m: list[float],
                    samples: int = 1) -> list[LinkBound]:
    """The bound for the target link at the given distances and each reference at its own."""
    r = scenario.radio
    n = r.path_loss_exponent
    out = []
    t_sigma = target_sigma(r).total_db
    for d in target_distances_m:
        out.append(LinkBound(scenario.targets[0].node_id, ROLE_TARGET, d, t_sigma,
                             float(range_crb_m(d, t_sigma, n, samples))))
    r_sigma = reference_sigma(r).total_db
    for node in scenario.references:
        x, y = node.position
        d = math.hypot(x - scenario.wap[0], y - scenario.wap[1])
        out.append(LinkBound(node.node_id, ROLE_REFERENCE, d, r_sigma,
                             float(range_crb_m(d, r_sigma, n, samples))))
    return out
