"""Coordinator milliseconds -> CCU session time, fitted robustly over a session.

Every READING carries `coord_ms`, the coordinator's millis() when the ESP-NOW
frame arrived. The CCU stamps the USB chunk that completed the frame with its
own clock. The host stamp is the coordinator time plus a transfer delay that
is never negative and sometimes large (USB polling, buffering, a busy host):

    host_t = offset + rate * coord_s + delay,   delay >= 0

So the line sits on the *lower envelope* of the (coord_s, host_t) points. We
take the line that lies below every point and is as close to them as possible
(minimum total delay): a linear program whose optimum is the edge of the lower
convex hull above the mean coordinator time. It has no tuning constant, is
unaffected by any number of late arrivals, and follows crystal drift through
`rate`. A coordinator reboot (its millis() restarts) starts a new segment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# The coordinator's clock going back by more than this is a reboot (frames from
# different nodes may arrive slightly out of order, never by a second).
SEGMENT_JUMP_S = 1.0
# An offset step larger than this is not a transfer delay (a reboot that went
# unseen, a host that slept).
STEP_S = 5.0
# Crystal drift is tens of ppm; a fitted rate outside this is a broken fit.
MAX_RATE_ERROR = 0.01


@dataclass(frozen=True)
class ClockSegment:
    """One stretch of coordinator uptime and its line."""

    first_ms: int
    last_ms: int
    offset_s: float  # host time at coord_ms == 0
    rate: float  # host seconds per coordinator second (1 + drift)
    points: int
    median_delay_s: float  # how late the median frame arrived above the line
    max_delay_s: float
    # False when the points admit no plausible line (a rate off by more than
    # MAX_RATE_ERROR: a replay played faster than real time, a stalled reader);
    # then the segment's points keep their arrival times.
    fitted: bool = True

    def host_time(self, coord_ms: np.ndarray | float) -> np.ndarray:
        return self.offset_s + self.rate * (np.asarray(coord_ms, dtype=np.float64) / 1000.0)


@dataclass(frozen=True)
class ClockFit:
    segments: tuple[ClockSegment, ...]
    labels: np.ndarray  # segment index of every input point
    coord_ms: np.ndarray  # the input points, kept so aligned() can map them
    host_t: np.ndarray

    def aligned(self) -> np.ndarray:
        """Session time of each input point (in the order given to fit_clock). A
        segment without a usable line (see ClockSegment.fitted) keeps arrival times."""
        out = self.host_t.copy()
        for k, seg in enumerate(self.segments):
            if seg.fitted:
                sel = self.labels == k
                out[sel] = seg.host_time(self.coord_ms[sel])
        return out


def _lower_hull(x: np.ndarray, y: np.ndarray) -> list[int]:
    """Indices of the lower convex hull of points sorted by x (monotone chain)."""
    hull: list[int] = []
    for i in range(len(x)):
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            cross = (x[b] - x[a]) * (y[i] - y[a]) - (y[b] - y[a]) * (x[i] - x[a])
            if cross <= 0:
                hull.pop()
            else:
                break
        hull.append(i)
    return hull


def _fit_segment(coord_s: np.ndarray, host_t: np.ndarray) -> tuple[float, float] | None:
    """(offset, rate) of the tightest line below every point; None if implausible."""
    # Only the earliest arrival per coordinator millisecond can touch the envelope.
    order = np.lexsort((host_t, coord_s))
    cs, ht = coord_s[order], host_t[order]
    first = np.concatenate([[True], np.diff(cs) > 0])
    cs, ht = cs[first], ht[first]
    if len(cs) < 2 or cs[-1] - cs[0] < 1.0:
        return float(np.min(ht - cs)), 1.0  # too short to see drift: rate 1
    # Work relative to the first point: keeps the hull arithmetic well conditioned.
    x, y = cs - cs[0], ht - cs
    hull = _lower_hull(x, y)
    mean_x = float(np.mean(coord_s) - cs[0])
    hx = x[hull]
    j = int(np.clip(np.searchsorted(hx, mean_x), 1, len(hull) - 1))
    a, b = hull[j - 1], hull[j]
    slope = (y[b] - y[a]) / (x[b] - x[a])  # of host - coord: rate - 1
    if abs(slope) > MAX_RATE_ERROR:
        return None
    intercept = y[a] - slope * x[a]
    rate = 1.0 + slope
    offset = intercept - rate * cs[0] + cs[0]
    return float(offset), float(rate)


def segment_labels(coord_ms: np.ndarray, host_t: np.ndarray) -> np.ndarray:
    """Segment index per point, in the order received: a new segment wherever the
    coordinator's clock went backwards (a reboot restarts millis()) or its offset
    to the host clock stepped by more than any transfer delay could explain."""
    coord_s = np.asarray(coord_ms, dtype=np.float64) / 1000.0
    apparent = np.asarray(host_t, dtype=np.float64) - coord_s
    labels = np.zeros(len(coord_s), dtype=np.int64)
    if len(coord_s) < 2:
        return labels
    # The running minimum of the offset is the envelope so far: a burst of late
    # frames rises above it and falls back, a real step stays.
    back = np.diff(coord_s) < -SEGMENT_JUMP_S
    low, segment = apparent[0], 0
    for i in range(1, len(coord_s)):
        if back[i - 1] or abs(apparent[i] - low) > STEP_S:
            segment, low = segment + 1, apparent[i]
        else:
            low = min(low, apparent[i])
        labels[i] = segment
    return labels


def fit_clock(coord_ms: Sequence[int] | np.ndarray, host_t: Sequence[float] | np.ndarray
              ) -> ClockFit:
    """Fit the coordinator->host mapping over a whole session."""
    coord_ms = np.asarray(coord_ms, dtype=np.float64)
    host_t = np.asarray(host_t, dtype=np.float64)
    if coord_ms.shape != host_t.shape:
        raise ValueError("coord_ms and host_t must have the same length")
    labels = segment_labels(coord_ms, host_t)
    segments = []
    for k in range(int(labels.max()) + 1 if len(labels) else 0):
        sel = labels == k
        cs, ht = coord_ms[sel] / 1000.0, host_t[sel]
        line = _fit_segment(cs, ht)
        offset, rate = line if line is not None else (math.nan, math.nan)
        delay = ht - (offset + rate * cs) if line is not None else np.zeros(len(cs))
        segments.append(ClockSegment(int(coord_ms[sel].min()), int(coord_ms[sel].max()),
                                     offset, rate, int(sel.sum()),
                                     float(np.median(delay)), float(delay.max()),
                                     fitted=line is not None))
    return ClockFit(tuple(segments), labels, coord_ms, host_t)
