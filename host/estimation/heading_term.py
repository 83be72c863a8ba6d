"""One target's heading input and the correction it gives its RSSI, for the live path.

A heading arrives from any source (`observe_heading`, with the time it was measured);
it is used only while younger than `max_age_s`. With a heading in force, the target's
readings teach its pattern (label-free, host.estimation.antenna.OnlinePattern), unless
a fitted pattern was given (a spin's file: `host.infer --antenna FILE`), and the RSSI
the network reads is the reading minus g(heading). `state` says whether the heading is
used, why not, and how settled the pattern is: host.runtime.state publishes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from host.core.defaults import HEADING_MAX_AGE_S
from host.estimation.antenna import HeadingPattern, OnlinePattern

SOURCE_LEARNED = "learned"
SOURCE_FILE = "file"


@dataclass(frozen=True)
class HeadingState:
    """What the status says about one target's heading term at one tick."""

    used: bool
    reason: str | None  # why not used (None when used)
    age_s: float  # of the heading in force (NaN: never had one)
    pattern_source: str  # SOURCE_LEARNED or SOURCE_FILE
    peak_to_peak_db: float
    peak_to_peak_sd_db: float
    settled: bool

    def to_dict(self) -> dict[str, object]:
        def r(v: float) -> float | None:
            return round(v, 2) if math.isfinite(v) else None
        return {"used": self.used, "reason": self.reason, "age_s": r(self.age_s),
                "pattern": {"source": self.pattern_source,
                            "peak_to_peak_db": r(self.peak_to_peak_db),
                            "peak_to_peak_sd_db": r(self.peak_to_peak_sd_db),
                            "settled": self.settled}}


class HeadingTerm:
    """A target's latest heading and its pattern (learned, or fixed from a file)."""

    def __init__(self, max_age_s: float = HEADING_MAX_AGE_S,
                 pattern: HeadingPattern | None = None) -> None:
        if not max_age_s > 0:
            raise ValueError(f"the heading's age limit must be > 0 s, got {max_age_s}")
        self.max_age_s = max_age_s
        self.fixed = pattern
        self.learner = OnlinePattern(order=pattern.order) if pattern is not None else \
            OnlinePattern()
        self._heading_t = math.nan
        self._heading_deg = math.nan
        self._learned_at = math.nan  # receive time of the last reading learned from

    @property
    def pattern(self) -> HeadingPattern:
        return self.fixed if self.fixed is not None else self.learner.pattern()

    def observe_heading(self, t_s: float, heading_deg: float) -> None:
        """A heading measured at t_s (host clock); non-finite values are ignored."""
        if math.isfinite(t_s) and math.isfinite(heading_deg) and not t_s < self._heading_t:
            self._heading_t, self._heading_deg = t_s, heading_deg % 360.0

    def heading_at(self, t_s: float) -> float:
        """The heading in force at t_s, NaN when there is none or it is too old."""
        if not math.isfinite(self._heading_t) or t_s - self._heading_t > self.max_age_s:
            return math.nan
        return self._heading_deg

    def learn(self, heard_t_s: float, rssi_dbm: float) -> None:
        """A reading of the target received at heard_t_s: the learner takes each reading
        once, and only with a heading in force then."""
        if self.fixed is not None or heard_t_s == self._learned_at:
            return
        heading = self.heading_at(heard_t_s)
        if math.isfinite(heading):
            self.learner.update(heard_t_s, heading, rssi_dbm)
            self._learned_at = heard_t_s

    def corrected(self, t_s: float, rssi_dbm: float) -> float:
        """The reading minus g(heading in force); unchanged without one."""
        heading = self.heading_at(t_s)
        if not (math.isfinite(heading) and math.isfinite(rssi_dbm)):
            return rssi_dbm
        return float(rssi_dbm - self.pattern.gain_db(heading)[0])

    def state(self, t_s: float) -> HeadingState:
        age = t_s - self._heading_t if math.isfinite(self._heading_t) else math.nan
        used = math.isfinite(self.heading_at(t_s))
        reason = None if used else ("no heading received" if not math.isfinite(age) else
                                    f"heading {age:.1f} s old, over its limit "
                                    f"{self.max_age_s:g} s")
        p = self.pattern
        return HeadingState(used, reason, age, SOURCE_FILE if self.fixed is not None
                            else SOURCE_LEARNED, p.peak_to_peak_db(), p.peak_to_peak_sd_db(),
                            p.settled)
