"""The ceiling camera's track of the robot, as a tracker would report it.

Millimetre noise on every frame; bursts in which the tracker locks onto a red
object elsewhere in the room for single frames (the jumps out and straight
back in the authors' distance column); and runs of frames without a trusted
detection (quality 0, position empty: a gap, never a guess). The robot carries a
marker: each trusted frame reports the path's heading with the detector's noise
(source "marker"); a frame locked onto a red distractor has no heading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.sim.motion import Trajectory
from host.sim.scenario import CameraParams

_DISTRACTOR_JITTER_M = 0.003


@dataclass(frozen=True)
class CameraTrack:
    t_s: np.ndarray  # (F,)
    x_m: np.ndarray  # (F,) NaN in gaps
    y_m: np.ndarray
    quality: np.ndarray  # (F,) 1 = trusted detection, 0 = gap
    glitch: np.ndarray  # (F,) bool: this frame reports the distractor (simulator's truth)
    heading_deg: np.ndarray | None = None  # (F,) [0, 360), NaN where none; None: no marker
    marker_id: int | None = None


def _bursts(n: int, rate_per_frame: float, mean_len: float, rng: np.random.Generator
            ) -> np.ndarray:
    """Boolean mask of frames inside randomly placed bursts of geometric length."""
    starts = np.flatnonzero(rng.random(n) < rate_per_frame)
    lengths = rng.geometric(1.0 / max(mean_len, 1.0), len(starts))
    edges = np.zeros(n + 1, dtype=np.int64)
    np.add.at(edges, starts, 1)
    np.add.at(edges, np.minimum(starts + lengths, n), -1)
    return np.cumsum(edges[:-1]) > 0


def camera_track(trajectory: Trajectory, duration_s: float, params: CameraParams,
                 distractor_xy: tuple[float, float], rng: np.random.Generator) -> CameraTrack:
    period = 1.0 / params.fps
    phase = rng.uniform(0.0, period)
    t = phase + np.arange(int(np.floor((duration_s - phase) / period)) + 1) * period
    xy = trajectory.position(t) + rng.normal(0.0, params.noise_m, (len(t), 2))
    in_burst = _bursts(len(t), params.glitch_burst_rate_hz * period, params.glitch_burst_frames,
                       rng)
    glitch = in_burst & (rng.random(len(t)) < params.glitch_fraction_in_burst)
    xy[glitch] = np.asarray(distractor_xy) + rng.normal(0.0, _DISTRACTOR_JITTER_M,
                                                        (int(glitch.sum()), 2))
    gap = _bursts(len(t), params.gap_rate_hz * period, params.gap_frames, rng)
    xy[gap] = np.nan
    quality = np.where(gap, 0.0, 1.0)
    # Drawn last, so the positions are the same draws as before the heading was added.
    heading = (trajectory.heading_deg(t) + rng.normal(0.0, params.heading_noise_deg, len(t))
               ) % 360.0
    heading[gap | glitch] = np.nan
    return CameraTrack(t, xy[:, 0], xy[:, 1], quality, glitch & ~gap, heading,
                       params.marker_id)
