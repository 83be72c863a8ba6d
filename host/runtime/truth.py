"""Ground truth for a replayed session: the camera's distance, position and heading at
each tick, running MAE of the model and, over exactly the same ticks, of the constant
baseline."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from host.core.camera_file import read_camera
from host.core.session import CAMERA_FILE, SessionMeta
from host.link.ticks import Arena, interpolate_camera, interpolate_heading, tick_grid


class CameraTruth:
    """The camera track's target-to-WAP distance, position and heading, by tick time.

    Interpolated once onto the tick grid with the same gap rule as the tick
    tables (host.link.ticks), so a camera gap is NaN here too, never a guess.
    The heading (degrees, [0, 360), counter-clockwise from the arena's +x; see
    host.core.camera_file.CameraSample) is what an estimator that models the antenna's
    pattern reads, with its source ("marker", "motion" or "none").
    """

    def __init__(self, t_s: np.ndarray, distance_m: np.ndarray, tick_s: float,
                 target_id: int, x_m: np.ndarray | None = None,
                 y_m: np.ndarray | None = None, heading_deg: np.ndarray | None = None,
                 heading_source: np.ndarray | None = None) -> None:
        self._t = np.asarray(t_s, dtype=np.float64)
        self._distance = distance_m
        self._x = x_m
        self._y = y_m
        self._heading = heading_deg
        self._heading_source = heading_source
        self.tick_s = tick_s
        self.target_id = target_id
        self.outside_arena = 0  # camera fixes dropped: outside the arena (+ margin)

    @classmethod
    def from_session(cls, directory: Path, meta: SessionMeta, tick_s: float
                     ) -> CameraTruth | None:
        path = directory / CAMERA_FILE
        if not path.is_file() or not meta.target_ids:
            return None
        camera = read_camera(path, torn_tail_ok=True)  # a recorder killed mid-row
        if not camera:
            return None
        grid = tick_grid(np.array([c.t_s for c in camera]), tick_s)  # no ticks across gaps
        arena = Arena.of(meta.wap, meta.nodes)
        x, y = interpolate_camera(camera, grid, arena=arena)
        distance = np.hypot(x - meta.wap.x_m, y - meta.wap.y_m)
        heading, source = interpolate_heading(camera, grid)
        target = int(meta.extra.get("truth_target", meta.target_ids[0]))
        truth = cls(grid, distance, tick_s, target, x, y, heading, source)
        truth.outside_arena = arena.outside(camera)
        return truth

    def _index(self, t_s: float) -> int | None:
        """The grid tick nearest t_s, if one is within half a tick."""
        if not len(self._t) or not math.isfinite(t_s):
            return None
        k = int(np.searchsorted(self._t, t_s))
        best = min((j for j in (k - 1, k) if 0 <= j < len(self._t)),
                   key=lambda j: abs(self._t[j] - t_s))
        return best if abs(self._t[best] - t_s) <= self.tick_s / 2 else None

    def at(self, t_s: float) -> float:
        k = self._index(t_s)
        return math.nan if k is None else float(self._distance[k])

    def position_at(self, t_s: float) -> tuple[float, float] | None:
        """The camera's (x, y) in the arena frame at t_s; None in a gap or without one."""
        k = self._index(t_s)
        if k is None or self._x is None or self._y is None:
            return None
        x, y = float(self._x[k]), float(self._y[k])
        return (x, y) if math.isfinite(x) and math.isfinite(y) else None

    def heading_at(self, t_s: float) -> tuple[float, str] | None:
        """The camera's heading of the target at t_s and where it came from ("marker"
        or "motion"); None in a gap, before the robot moved (patch only) or without one."""
        k = self._index(t_s)
        if k is None or self._heading is None or self._heading_source is None:
            return None
        heading = float(self._heading[k])
        return (heading, str(self._heading_source[k])) if math.isfinite(heading) else None


@dataclass
class RunningError:
    """Mean absolute error over the estimates that had a ground truth so far."""

    total_abs_m: float = 0.0
    count: int = 0

    def update(self, estimate_m: float, truth_m: float) -> None:
        if math.isfinite(estimate_m) and math.isfinite(truth_m):
            self.total_abs_m += abs(estimate_m - truth_m)
            self.count += 1

    @property
    def mae_m(self) -> float:
        return self.total_abs_m / self.count if self.count else math.nan


@dataclass
class RunningComparison:
    """The model's running MAE beside the constant baseline's, over the same ticks.

    A tick counts for both only when the model gave an estimate and the camera a
    truth, so the two numbers are always comparable. `constant_m` is None for a
    model exported without it (its constant error then stays empty)."""

    constant_m: float | None
    model: RunningError = field(default_factory=RunningError)
    constant: RunningError = field(default_factory=RunningError)

    def update(self, estimate_m: float, truth_m: float) -> None:
        if not (math.isfinite(estimate_m) and math.isfinite(truth_m)):
            return
        self.model.update(estimate_m, truth_m)
        if self.constant_m is not None:
            self.constant.update(self.constant_m, truth_m)

    @property
    def count(self) -> int:
        return self.model.count
