"""What the live estimator gives for one tick: every target's estimate, its status, its
nodes' ages and, where known, its interval, probabilities, heading and pattern
(host.runtime.estimator makes it; the writers, MQTT and the web view read it)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from host.core.defaults import INTERVAL
from host.estimation.heading_term import PatternState

STATUS_OK = 0
STATUS_DEGRADED = 1
STATUS_NONE = 2
STATUS_IMPLAUSIBLE = 3  # RSSI the references cannot show: no estimate, and a reason
STATUS_NAMES = ("ok", "degraded", "none", "implausible")


def has_estimate(status: np.ndarray | int) -> np.ndarray:
    """Rows that carry an estimate: ok or degraded (not none, not implausible)."""
    return np.asarray(status) <= STATUS_DEGRADED


@dataclass
class TickResult:
    """Every target's estimate at one tick; arrays have one row per target."""

    t_s: float
    target_ids: np.ndarray  # (K,) int64
    node_labels: tuple[str, ...]  # columns of ages_s: "target", then reference ids
    status: np.ndarray  # (K,) int8, STATUS_*
    distance_m: np.ndarray  # (K,) float32, NaN without an estimate
    confidence: np.ndarray  # (K,) float32, probability of the chosen bin
    bin: np.ndarray  # (K,) int64, -1 without an estimate
    ages_s: np.ndarray  # (K, N) float32, age of each window column's latest reading
    reasons: dict[int, str] = field(default_factory=dict)  # row -> why degraded / none
    # (K, classes) bin probabilities (NaN rows without an estimate) and (K, N) the latest
    # RSSI of each window column: for outputs that show an interval or the raw readings.
    probabilities: np.ndarray | None = None
    rssi_dbm: np.ndarray | None = None
    raw_distance_m: np.ndarray | None = None  # (K,) the model's own arg-max distance
    interval_lo_m: np.ndarray | None = None  # (K,) the stated central interval (tracked)
    interval_hi_m: np.ndarray | None = None
    # the central mass the interval holds (--interval, else the model's, else 0.8): the
    # filter's interval, or the bin-probability interval outputs draw without a filter
    interval_level: float = INTERVAL
    # (K,) each target's heading (NaN: none, or older than its limit and so not used),
    # its age (NaN: never heard) and its source ("": none); host.link.heading_input.
    heading_deg: np.ndarray | None = None
    heading_age_s: np.ndarray | None = None
    heading_source: tuple[str, ...] = ()
    # Per row: the heading term's pattern (None: the target never had a heading).
    pattern: tuple[PatternState | None, ...] = ()

    def __len__(self) -> int:
        return len(self.target_ids)
