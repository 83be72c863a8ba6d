"""The tracker's motion prior a model carries, measured on its training windows' camera
tracks (host.estimation.tracker), and how it is written into the model's metadata."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from host.estimation.motion_prior import diffusion_from_track, max_speed_from_track
from host.estimation.tracker import TrackSettings
from host.learning.config import TrainConfig
from host.learning.dataset import WindowSet


def _per_session(windows: WindowSet, index: np.ndarray,
                 measure: Callable[[np.ndarray, np.ndarray], float]) -> list[float]:
    out = []
    for s in np.unique(windows.session[index]):
        part = index[windows.session[index] == s]
        part = part[np.argsort(windows.t_s[part], kind="stable")]
        out.append(measure(windows.t_s[part], windows.y_m[part]))
    return out


def training_speed(windows: WindowSet, index: np.ndarray) -> float:
    """The box prior's speed limit from training windows: the fastest session's 99th
    percentile of |Δd|/Δt over about a second (host.estimation.tracker)."""
    return max(_per_session(windows, index, max_speed_from_track),
               default=TrackSettings().max_speed_mps)


def training_diffusion(windows: WindowSet, index: np.ndarray) -> float:
    """The random-walk prior from training windows: the median over sessions of each
    one's mean squared displacement over ten seconds per second (host.estimation.tracker);
    the median, so one session's camera glitches do not set it."""
    q = [v for v in _per_session(windows, index, diffusion_from_track) if v > 0]
    return float(np.median(q)) if q else 0.0


def track_motion(cfg: TrainConfig, windows: WindowSet, index: np.ndarray) -> TrackSettings:
    """The motion prior a model trained on windows[index] carries (before calibration
    loosens a composing walk): the configuration's values, or the training data's where
    they are 0; the box alone for motion_prior "box"."""
    speed = cfg.max_speed_mps or training_speed(windows, index)
    if cfg.motion_prior == "box":
        return TrackSettings(max_speed_mps=speed, interval=cfg.interval)
    diffusion = cfg.diffusion_m2ps or training_diffusion(windows, index)
    if cfg.motion_prior == "composing-walk":
        return TrackSettings(max_speed_mps=speed, walk_m2ps=diffusion, interval=cfg.interval)
    return TrackSettings(max_speed_mps=speed, diffusion_m2ps=diffusion, interval=cfg.interval)


def motion_metadata(motion: TrackSettings, looseness: float) -> dict[str, float]:
    """The tracking metadata of a motion prior whose walk (if any) is `looseness` times
    the measured one: the walk the filter runs, and what it was made of."""
    out = {"max_speed_mps": motion.max_speed_mps}
    if motion.diffusion_m2ps > 0:
        out["diffusion_m2ps"] = motion.diffusion_m2ps
    if motion.walk_m2ps > 0:
        out["walk_m2ps"] = motion.walk_m2ps * looseness
        out["walk_measured_m2ps"] = motion.walk_m2ps
        out["walk_looseness"] = looseness
        out["walk_jump_rate_ps"] = motion.jump_rate_ps
    return out
