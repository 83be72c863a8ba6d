"""One target's heading term and the correction it gives its RSSI, for the live path.

The heading itself comes from the heading sources (host.link.heading_input: the
board's gyro, odometry, MQTT), which already refuse one older than its limit. With a
heading in force, each new reading of the target teaches its pattern (label-free,
host.estimation.antenna.OnlinePattern, from a flat start), unless a fitted pattern was
given (a spin's file: `host.infer --antenna FILE`), and the corrected reading is
the reading minus g(heading), which the filter weighs by the path-loss law
(host.estimation.path_loss) and, where the network was trained on corrected readings,
the network reads. `state` says how settled the pattern is (and, from the live
estimator, whether the law is warm): host.runtime.state publishes it beside the
heading's own fields.

`label_free_corrected` is the same per-tick steps over a whole recorded column (the held
replay's and training's held-out sessions'), so that offline the network is given what
the live estimator would have given it, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.estimation.antenna import HeadingPattern, OnlinePattern
from host.estimation.path_loss import PathLossState

SOURCE_LEARNED = "learned"
SOURCE_FILE = "file"


@dataclass(frozen=True)
class PatternState:
    """What the status says about one target's pattern at one tick."""

    source: str  # SOURCE_LEARNED or SOURCE_FILE
    peak_to_peak_db: float
    peak_to_peak_sd_db: float
    settled: bool
    readings: int  # learned from so far (0 for a file's)
    # The path-loss law of the corrected reading the filter weighs (None: not used).
    path_loss: PathLossState | None = None

    def to_dict(self) -> dict[str, object]:
        def r(v: float) -> float | None:
            return round(v, 2) if math.isfinite(v) else None
        return {"source": self.source, "peak_to_peak_db": r(self.peak_to_peak_db),
                "peak_to_peak_sd_db": r(self.peak_to_peak_sd_db), "settled": self.settled,
                "readings": self.readings,
                "path_loss": self.path_loss.to_dict() if self.path_loss is not None else None}


class HeadingTerm:
    """A target's pattern (learned, or fixed from a file) and its use on readings."""

    def __init__(self, pattern: HeadingPattern | None = None) -> None:
        self.fixed = pattern
        self.learner = OnlinePattern(order=pattern.order) if pattern is not None else \
            OnlinePattern()
        self._learned_at = math.nan  # receive time of the last reading learned from
        self._state_of: HeadingPattern | None = None
        self._summary = (math.nan, math.nan, False)

    @property
    def pattern(self) -> HeadingPattern:
        return self.fixed if self.fixed is not None else self.learner.pattern()

    def learn(self, heard_t_s: float, heading_deg: float, rssi_dbm: float,
              loss_db: float = 0.0) -> None:
        """A reading of the target received at heard_t_s, with the heading in force: the
        learner takes each reading once (a held reading is not new evidence).
        `loss_db`: the distance's part of the reading as the filter believes it (its
        posterior mean of 10 n log10 d, host.estimation.path_loss), added back so that
        the pattern is fitted to what distance does not explain (the EM step; 0: the
        distance term left in the residual, to average out over lanes)."""
        if self.fixed is not None or heard_t_s == self._learned_at:
            return
        if math.isfinite(heading_deg) and math.isfinite(rssi_dbm) and math.isfinite(loss_db):
            self.learner.update(heard_t_s, heading_deg, rssi_dbm + loss_db)
            self._learned_at = heard_t_s

    def corrected(self, heading_deg: float, rssi_dbm: float) -> float:
        """The reading minus g(heading); unchanged without a heading."""
        if not (math.isfinite(heading_deg) and math.isfinite(rssi_dbm)):
            return rssi_dbm
        return float(rssi_dbm - self.pattern.gain_at(heading_deg))

    def state(self) -> PatternState:
        p = self.pattern
        if self._state_of is not p:  # the pattern changes at most once a second
            self._state_of = p
            self._summary = (p.peak_to_peak_db(), p.peak_to_peak_sd_db(), p.settled)
        return PatternState(SOURCE_FILE if self.fixed is not None else SOURCE_LEARNED,
                            *self._summary, 0 if self.fixed is not None else self.learner.n)


def law_reading(heading_deg: np.ndarray, corrected_dbm: np.ndarray) -> np.ndarray:
    """(T,) float64: a target's corrected reading where a heading is in force, NaN
    elsewhere (an uncorrected reading says nothing the path-loss law of g can weigh):
    what training's held-out folds and the held replay give the law."""
    return np.where(np.isfinite(heading_deg), np.asarray(corrected_dbm, dtype=np.float64),
                    np.nan)


def label_free_corrected(heard_t_s: np.ndarray, heading_deg: np.ndarray,
                         rssi_dbm: np.ndarray, term: HeadingTerm | None = None) -> np.ndarray:
    """One target's column, tick by tick, as the live estimator corrects it: at each tick
    with a heading and a reading, the term learns the reading (once per `heard_t_s`, the
    time the reading was received), then the tick's value is the reading minus g(heading);
    unchanged where either is missing. `term`: a flat learned one by default (a new
    session). Headings and readings are taken as float32, as the live tick holds them,
    and the result is float32."""
    term = HeadingTerm() if term is None else term
    heading = np.asarray(heading_deg, dtype=np.float32)
    out = np.array(rssi_dbm, dtype=np.float32)
    heard = np.asarray(heard_t_s, dtype=np.float64)
    for i in np.flatnonzero(np.isfinite(heading) & np.isfinite(out)).tolist():
        h, y = float(heading[i]), float(out[i])
        term.learn(round(float(heard[i]), 6), h, y)
        out[i] = term.corrected(h, y)
    return out
