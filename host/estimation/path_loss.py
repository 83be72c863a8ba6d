"""The path-loss law as evidence for the forward filter, where the heading term is known.

The network was trained on the target's RSSI with the heading term g(heading) in it,
so its bin probabilities (and the temperature they were calibrated with) are as broad
as a 3-4 dB pattern makes them; subtracting g from its input narrows nothing it says.
Once g is known, the target's reading obeys

    y − g(heading) = level − 10 n log10 d + e,

with e what g leaves (the link's drift over seconds, fading, shadowing): about 2.5 dB
on the simulator against about 5 dB with g (tests/test_heading_evaluation.py). This
module turns that law into a likelihood over the filter's distance bins,

    log ℓ(bin b) = −w · (y − g − level + 10 n log10 d_b)² / (2 σ²),

multiplied into the network's tempered evidence, w = Δt / `decorrelation_s`: the
residual keeps its correlation for seconds, so a 20 Hz stream of readings counts as one
independent reading per `decorrelation_s` (the same argument as the pattern learner's).

The level and σ are the session's, learned label-free by EM against the filter's own
posterior: after each step the level's statistic takes y − g + 10 n E[log10 d] and σ²
the squared residual plus the posterior's own spread (10 n)² Var[log10 d], both
forgetting over `memory_s` (the level drifts). Until `warm_s` seconds of readings are
in, the law says nothing (flat likelihood): the filter runs on the network alone, whose
distance reading anchors the level. The exponent n is not learned: a free-space 2 by
default (the distance axis and the level cannot both be told apart from one link's
readings without labels; the network holds the scale).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# Free space; indoor line-of-sight links measure 1.6-2.2.
DEFAULT_EXPONENT = 2.0
# The residual's correlation time: the target link's drift loses half its correlation
# within about 5 s (docs/simulator.md, "The target link"), and the fading and a pattern
# still being learned hold it longer. On the tuning sessions (host.evaluate.heading,
# seeds 900-904, 20 min, the pattern learned) 10 s gave 0.61-0.83 x the constant and
# the stated 80 % interval covering 69-87 %, 5 s 0.60-0.83 and 64-83 % (pooled 0.70
# against 0.72); 2 s covered 66-74 % with the true pattern.
DEFAULT_DECORRELATION_S = 10.0
DEFAULT_MEMORY_S = 300.0
DEFAULT_WARM_S = 20.0
# σ never below this: a residual this small would be a level fitted to itself.
MIN_SIGMA_DB = 1.0
# σ's statistic before the law is warm (a 3 dB residual).
START_SIGMA_DB = 3.0


@dataclass(frozen=True)
class PathLossSettings:
    exponent: float = DEFAULT_EXPONENT
    decorrelation_s: float = DEFAULT_DECORRELATION_S
    memory_s: float = DEFAULT_MEMORY_S
    warm_s: float = DEFAULT_WARM_S
    min_sigma_db: float = MIN_SIGMA_DB


@dataclass(frozen=True)
class PathLossState:
    """What the status says about one target's path-loss evidence."""

    warm: bool
    level_db: float  # the learned level (dBm at 1 m), NaN before any reading
    sigma_db: float  # the residual's learned std
    exponent: float

    def to_dict(self) -> dict[str, object]:
        def r(v: float) -> float | None:
            return round(v, 2) if math.isfinite(v) else None
        return {"warm": self.warm, "level_db": r(self.level_db), "sigma_db": r(self.sigma_db),
                "exponent": self.exponent}


@dataclass
class PathLossEvidence:
    """One target's path-loss law over the filter's bins (module note): `likelihood`
    before the filter's step, `learn` with its posterior after."""

    edges_m: np.ndarray
    settings: PathLossSettings = field(default_factory=PathLossSettings)
    _level_sum: float = field(init=False, default=0.0)
    _residual_sum: float = field(init=False, default=0.0)
    _weight: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        edges = np.asarray(self.edges_m, dtype=np.float64)
        centres = 0.5 * (edges[1:] + edges[:-1])
        # 10 n log10 d per bin: what the law subtracts from the level there
        self._loss_db = 10.0 * self.settings.exponent * np.log10(centres)

    @property
    def warm(self) -> bool:
        return self._weight > self.settings.warm_s

    @property
    def level_db(self) -> float:
        return self._level_sum / self._weight if self._weight > 0 else math.nan

    @property
    def sigma_db(self) -> float:
        if self._weight <= 0:
            return math.nan
        return max(math.sqrt(self._residual_sum / self._weight), self.settings.min_sigma_db)

    def loss_db(self, posterior: np.ndarray) -> float:
        """The posterior mean of 10 n log10 d: the distance's part of a reading, as the
        filter believes it."""
        post = np.asarray(posterior, dtype=np.float64)
        return float(post @ self._loss_db / post.sum())

    def likelihood(self, dt_s: float, corrected_dbm: float) -> np.ndarray:
        """(B,) the law's likelihood of each bin for one heading-corrected reading that
        stands for dt_s of the stream (ones while not warm or without a reading); its
        maximum is 1, so the evidence it multiplies keeps its scale."""
        if not (self.warm and math.isfinite(corrected_dbm)):
            return np.ones(len(self._loss_db))
        w = min(max(dt_s, 0.0) / self.settings.decorrelation_s, 1.0)
        z = (corrected_dbm - self.level_db + self._loss_db) / self.sigma_db
        return np.exp(-0.5 * w * (z * z - float(np.min(z * z))))

    def learn(self, dt_s: float, corrected_dbm: float, posterior: np.ndarray) -> None:
        """The EM step: the reading with the filter's posterior after it (B,)."""
        if not math.isfinite(corrected_dbm):
            return
        dt = min(max(dt_s, 0.0), 60.0)
        post = np.asarray(posterior, dtype=np.float64)
        post = post / post.sum()
        mean = float(post @ self._loss_db)
        spread = float(post @ self._loss_db ** 2) - mean * mean
        decay = math.exp(-dt / self.settings.memory_s)
        if self.warm:
            residual = (corrected_dbm - self.level_db + mean) ** 2 + max(spread, 0.0)
        else:
            residual = START_SIGMA_DB ** 2
        self._level_sum = self._level_sum * decay + dt * (corrected_dbm + mean)
        self._residual_sum = self._residual_sum * decay + dt * residual
        self._weight = self._weight * decay + dt

    def state(self) -> PathLossState:
        return PathLossState(self.warm, self.level_db, self.sigma_db, self.settings.exponent)
