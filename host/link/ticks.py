"""Turning irregular node readings and camera frames into regular ticks.

Nodes report on their own schedules and the camera on its own; models want one
row every 50 ms with every node's latest value. The live path (`host.infer`)
feeds readings one at a time into a `TickAssembler`; the offline path
(`host.collect rebuild`, the simulator) calls `derive_ticks` on a whole
session. Both define "latest value" and "age" the same way: the newest reading
received at or before the tick, and how long before the tick it was received.
Ticks cover the stretches with data only: across a jump of more than GAP_S
(host.core.limits) there are none (`tick_grid`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from host.core.camera_file import CameraSample
from host.core.defaults import TICK_S
from host.core.limits import ARENA_MARGIN_M, GAP_S, SESSION_MAX_ROWS, LimitError, check_tick
from host.core.session import NodeInfo, Point, TickTable

# Camera samples further apart than this are not bridged by interpolation:
# the tick between them is a ground-truth gap, never a guess.
DEFAULT_CAMERA_MAX_GAP_S = 0.25


class TickAssembler:
    """Latest reading and its age per node, updated one reading at a time."""

    def __init__(self, node_ids: Sequence[int]) -> None:
        self.node_ids = tuple(node_ids)
        self._column = {node_id: j for j, node_id in enumerate(self.node_ids)}
        self._rssi = np.full(len(self.node_ids), np.nan, dtype=np.float32)
        self._received_s = np.full(len(self.node_ids), np.nan, dtype=np.float64)
        self.unknown_node_readings = 0

    def add(self, t_s: float, node_id: int, rssi_dbm: float) -> None:
        j = self._column.get(node_id)
        if j is None:
            self.unknown_node_readings += 1
            return
        self._rssi[j] = rssi_dbm
        self._received_s[j] = t_s

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(rssi_dbm, age_s) of every node at time t_s; NaN for a node never heard."""
        age = (t_s - self._received_s).astype(np.float32)
        return self._rssi.copy(), age


@dataclass(frozen=True)
class TimedReading:
    """One node reading on the CCU's clock."""

    t_s: float
    node_id: int
    rssi_dbm: float


def latest_before(times: np.ndarray, values: np.ndarray, ticks: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """For each tick, the newest value with time <= tick, and its age (NaN if none)."""
    idx = np.searchsorted(times, ticks, side="right") - 1
    have = idx >= 0
    rssi = np.full(len(ticks), np.nan, dtype=np.float32)
    age = np.full(len(ticks), np.nan, dtype=np.float32)
    rssi[have] = values[idx[have]]
    age[have] = ticks[have] - times[idx[have]]
    return rssi, age


@dataclass(frozen=True)
class Arena:
    """Where a camera fix can be: the WAP's and the placed nodes' bounding box, widened
    by ARENA_MARGIN_M. A fix outside it (a reflection, a calibration gone wrong, 1 km
    away) is no truth: it is dropped like an untrusted one, and counted."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @classmethod
    def of(cls, wap: Point, nodes: Sequence[NodeInfo], margin_m: float = ARENA_MARGIN_M
           ) -> Arena:
        xs = [wap.x_m] + [n.x_m for n in nodes if n.x_m is not None and n.y_m is not None]
        ys = [wap.y_m] + [n.y_m for n in nodes if n.x_m is not None and n.y_m is not None]
        return cls(min(xs) - margin_m, max(xs) + margin_m, min(ys) - margin_m,
                   max(ys) + margin_m)

    def holds(self, x_m: float, y_m: float) -> bool:
        return self.x_min <= x_m <= self.x_max and self.y_min <= y_m <= self.y_max

    def outside(self, camera: Sequence[CameraSample]) -> int:
        """Trusted fixes (quality > 0) outside the arena."""
        return sum(1 for s in camera if s.quality > 0 and np.isfinite(s.x_m)
                   and np.isfinite(s.y_m) and not self.holds(s.x_m, s.y_m))


def interpolate_camera(camera: Sequence[CameraSample], ticks: np.ndarray,
                       max_gap_s: float = DEFAULT_CAMERA_MAX_GAP_S,
                       arena: Arena | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Target x, y at each tick from trusted camera samples (inside `arena`, when
    given); NaN across gaps."""
    good = [s for s in camera if s.quality > 0 and np.isfinite(s.x_m) and np.isfinite(s.y_m)
            and (arena is None or arena.holds(s.x_m, s.y_m))]
    x = np.full(len(ticks), np.nan)
    y = np.full(len(ticks), np.nan)
    if len(good) < 2:
        return x, y
    t = np.array([s.t_s for s in good])
    cx = np.array([s.x_m for s in good])
    cy = np.array([s.y_m for s in good])
    right = np.searchsorted(t, ticks, side="left")
    inside = (right > 0) & (right < len(t))
    exact = (right < len(t)) & (t[np.minimum(right, len(t) - 1)] == ticks)
    left = np.clip(right - 1, 0, len(t) - 1)
    right = np.clip(right, 0, len(t) - 1)
    bridged = inside & ((t[right] - t[left]) <= max_gap_s)
    ok = bridged | exact
    xi = np.interp(ticks, t, cx)
    yi = np.interp(ticks, t, cy)
    x[ok] = xi[ok]
    y[ok] = yi[ok]
    return x, y


def interpolate_heading(camera: Sequence[CameraSample], ticks: np.ndarray,
                        max_gap_s: float = DEFAULT_CAMERA_MAX_GAP_S
                        ) -> tuple[np.ndarray, np.ndarray]:
    """(heading_deg, heading_source) at each tick from the trusted samples that have a
    heading: interpolated the short way round between the two around the tick, in
    [0, 360), NaN (source "none") where they are further apart than `max_gap_s`. The
    source is the earlier sample's ("marker" or "motion")."""
    good = [s for s in camera if s.quality > 0 and np.isfinite(s.heading_deg)]
    heading = np.full(len(ticks), np.nan)
    source = np.full(len(ticks), "none", dtype=object)
    if not good:
        return heading, source
    t = np.array([s.t_s for s in good])
    # Unwrapped, a turn through 0/360 interpolates through 0/360, not back round.
    turned = np.degrees(np.unwrap(np.radians([s.heading_deg for s in good])))
    right = np.searchsorted(t, ticks, side="left")
    exact = (right < len(t)) & (t[np.minimum(right, len(t) - 1)] == ticks)
    left = np.clip(right - 1, 0, len(t) - 1)
    right_c = np.clip(right, 0, len(t) - 1)
    bridged = (right > 0) & (right < len(t)) & ((t[right_c] - t[left]) <= max_gap_s)
    ok = bridged | exact
    heading[ok] = np.interp(ticks[ok], t, turned) % 360.0
    names = np.array([s.heading_source for s in good], dtype=object)
    source[ok] = names[np.where(exact, right_c, left)[ok]]
    return heading, source


def tick_grid(times: np.ndarray, tick_s: float, gap_s: float = GAP_S) -> np.ndarray:
    """Tick times (multiples of tick_s) over the stretches where `times` has data: none
    across a jump of more than gap_s between consecutive times (a stopped recorder, a
    reset clock), so a gap in time is a gap in the table, never rows ticked through it.
    The row count is checked against SESSION_MAX_ROWS before anything is allocated."""
    check_tick("tick_s", tick_s)
    times = np.sort(np.asarray(times, dtype=np.float64))
    if len(times) == 0:
        return np.empty(0)
    breaks = np.flatnonzero(np.diff(times) > gap_s)
    starts = np.ceil(times[np.r_[0, breaks + 1]] / tick_s)
    ends = np.floor(times[np.r_[breaks, len(times) - 1]] / tick_s)
    counts = np.maximum(ends - starts + 1, 0)
    rows = int(counts.sum())
    if rows > SESSION_MAX_ROWS:
        raise LimitError(f"{rows} ticks of {tick_s:g} s, more than {SESSION_MAX_ROWS}")
    return np.concatenate([np.arange(a, b + 1) for a, b in zip(starts, ends, strict=True)]
                          ) * tick_s


def derive_ticks(readings: Sequence[TimedReading], camera: Sequence[CameraSample],
                 node_ids: Sequence[int], wap: Point, tick_s: float = TICK_S,
                 start_s: float | None = None, end_s: float | None = None,
                 arena: Arena | None = None) -> TickTable:
    """The tick table of a whole session (readings need not be sorted)."""
    node_ids = tuple(node_ids)
    times = np.array([r.t_s for r in readings] + [s.t_s for s in camera], dtype=np.float64)
    if not len(times):
        raise ValueError("no readings and no camera samples: nothing to derive ticks from")
    start_s = float(times.min()) if start_s is None else start_s
    end_s = float(times.max()) if end_s is None else end_s
    inside = times[(times >= start_s) & (times <= end_s)]
    ticks = tick_grid(np.r_[start_s, inside, end_s], tick_s)
    rssi = np.full((len(ticks), len(node_ids)), np.nan, dtype=np.float32)
    age = np.full((len(ticks), len(node_ids)), np.nan, dtype=np.float32)
    by_node: dict[int, list[tuple[float, float]]] = {node_id: [] for node_id in node_ids}
    for r in readings:  # one pass, not one per node: sessions hold ~10^5 readings
        if r.node_id in by_node:
            by_node[r.node_id].append((r.t_s, r.rssi_dbm))
    for j, node_id in enumerate(node_ids):
        if not by_node[node_id]:
            continue
        arr = np.array(sorted(by_node[node_id]), dtype=np.float64)
        rssi[:, j], age[:, j] = latest_before(arr[:, 0], arr[:, 1], ticks)
    x, y = interpolate_camera(camera, ticks, arena=arena)
    distance = np.hypot(x - wap.x_m, y - wap.y_m)
    return TickTable(t_s=ticks, node_ids=node_ids, rssi_dbm=rssi, age_s=age,
                     distance_m=distance, x_m=x, y_m=y)
