"""Robot trajectories: the authors' lawnmower sweeps and smooth random paths.

A trajectory is a polyline (the path on the floor) plus a schedule that says
how far along it the robot is at any time, so positions at arbitrary times
(beacons, samples, camera frames) come from one vectorised lookup. The
authors' robot moved stop-and-go (a few centimetres, a pause, again: visible in
their camera distance), which the lawnmower schedule reproduces; with
`step_m = 0` it drives continuously.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.sim.scenario import MotionParams, Rect

_SPLINE_POINTS_PER_SEGMENT = 24


@dataclass(frozen=True)
class Trajectory:
    """Positions along a polyline, driven by an arc-length schedule."""

    path_xy: np.ndarray  # (P, 2) polyline vertices, metres
    path_s: np.ndarray  # (P,) cumulative arc length at each vertex
    schedule_t: np.ndarray  # (K,) times, increasing
    schedule_s: np.ndarray  # (K,) arc length reached at those times (non-decreasing)

    def arc_length(self, t_s: np.ndarray) -> np.ndarray:
        return np.interp(t_s, self.schedule_t, self.schedule_s)

    def position(self, t_s: np.ndarray) -> np.ndarray:
        """(len(t), 2) positions in metres."""
        s = self.arc_length(np.asarray(t_s, dtype=np.float64))
        x = np.interp(s, self.path_s, self.path_xy[:, 0])
        y = np.interp(s, self.path_s, self.path_xy[:, 1])
        return np.column_stack([x, y])

    def heading_deg(self, t_s: np.ndarray) -> np.ndarray:
        """Direction of the path segment the robot is on (for drawing it)."""
        s = self.arc_length(np.asarray(t_s, dtype=np.float64))
        seg = np.clip(np.searchsorted(self.path_s, s, side="right") - 1, 0, len(self.path_s) - 2)
        d = self.path_xy[seg + 1] - self.path_xy[seg]
        return np.degrees(np.arctan2(d[:, 1], d[:, 0]))


def _cumulative_length(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])


def lawnmower_path(region: Rect, lane_axis: str, spacing_m: float, start_lane: int,
                   min_length_m: float) -> np.ndarray:
    """Back-and-forth passes over the region, sweeping across and back until long enough."""
    across_lo, across_hi = ((region.x_min, region.x_max) if lane_axis == "y"
                            else (region.y_min, region.y_max))
    along_lo, along_hi = ((region.y_min, region.y_max) if lane_axis == "y"
                          else (region.x_min, region.x_max))
    n_lanes = max(2, int(np.floor((across_hi - across_lo) / spacing_m)) + 1)
    lanes = np.linspace(across_lo, across_hi, n_lanes)
    # Sweep over the lanes and back, the end lanes driven twice (there and back along
    # them): a sweep then has an odd number of passes between two visits of a lane, so
    # every lane is driven in both directions in turn, as the authors' robot's heading
    # is not a function of where it is (issue 22). Without the repeat each lane kept one
    # direction, and a smooth x, y field could stand in for the heading.
    order = np.concatenate([np.arange(n_lanes), np.arange(n_lanes - 1, -1, -1)])
    order = np.roll(order, -(start_lane % len(order)))
    lane_length = along_hi - along_lo
    n_passes = int(np.ceil(min_length_m / (lane_length + spacing_m))) + 2
    points, forward = [], True
    for k in range(n_passes):
        a = lanes[order[k % len(order)]]
        ends = (along_lo, along_hi) if forward else (along_hi, along_lo)
        points += [(a, ends[0]), (a, ends[1])]
        forward = not forward
    xy = np.array(points)
    return xy if lane_axis == "y" else xy[:, ::-1].copy()


def random_smooth_path(region: Rect, n_waypoints: int, rng: np.random.Generator) -> np.ndarray:
    """A closed Catmull-Rom spline through random waypoints, clipped to the region."""
    wp = np.column_stack([rng.uniform(region.x_min, region.x_max, n_waypoints),
                          rng.uniform(region.y_min, region.y_max, n_waypoints)])
    p0, p1 = np.roll(wp, 1, axis=0), wp
    p2, p3 = np.roll(wp, -1, axis=0), np.roll(wp, -2, axis=0)
    u = np.linspace(0.0, 1.0, _SPLINE_POINTS_PER_SEGMENT, endpoint=False)[None, :, None]
    curve = 0.5 * ((2 * p1[:, None]) + (-p0 + p2)[:, None] * u
                   + (2 * p0 - 5 * p1 + 4 * p2 - p3)[:, None] * u**2
                   + (-p0 + 3 * p1 - 3 * p2 + p3)[:, None] * u**3)
    xy = curve.reshape(-1, 2)
    xy = np.vstack([xy, xy[:1]])
    xy[:, 0] = np.clip(xy[:, 0], region.x_min, region.x_max)
    xy[:, 1] = np.clip(xy[:, 1], region.y_min, region.y_max)
    return xy


def _stop_and_go_schedule(duration_s: float, p: MotionParams, rng: np.random.Generator
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Times and arc lengths of a robot that moves step_m, pauses, and moves again."""
    move_s = p.step_m / p.speed_mps
    mean_cycle = move_s + p.dwell_s
    n = int(np.ceil(duration_s / max(mean_cycle, 1e-3))) + 4
    dwell = np.maximum(p.dwell_s + rng.uniform(-p.dwell_jitter_s, p.dwell_jitter_s, n), 0.0)
    start = np.concatenate([[0.0], np.cumsum(move_s + dwell)[:-1]])
    s0 = np.arange(n) * p.step_m
    t = np.column_stack([start, start + move_s]).ravel()
    s = np.column_stack([s0, s0 + p.step_m]).ravel()
    return t, s


def make_trajectory(p: MotionParams, duration_s: float, rng: np.random.Generator
                    ) -> Trajectory:
    """A trajectory that lasts at least duration_s."""
    stop_and_go = p.step_m > 0 and p.dwell_s > 0
    if stop_and_go:
        t, s = _stop_and_go_schedule(duration_s, p, rng)
    else:
        t = np.array([0.0, duration_s + 1.0])
        s = t * p.speed_mps
    length = float(s[-1]) + 1.0
    if p.pattern == "lawnmower":
        lanes = max(1, int(np.floor((p.region.width if p.lane_axis == "y"
                                     else p.region.depth) / p.lane_spacing_m)) + 1)
        start = int(rng.integers(0, 2 * lanes)) if p.start_lane < 0 else p.start_lane
        path = lawnmower_path(p.region, p.lane_axis, p.lane_spacing_m, start, length)
    else:
        path = random_smooth_path(p.region, p.random_waypoints, rng)
        loop = _cumulative_length(path)[-1]
        repeats = int(np.ceil(length / loop))
        path = np.vstack([path] + [path[1:]] * (repeats - 1))
    return Trajectory(path, _cumulative_length(path), t, s)
