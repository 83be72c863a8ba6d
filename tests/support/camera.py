"""The simulated camera: the arena's corners, a robot's sweep, and a video of it."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from host.core.sankhe2019 import REFERENCE_POSITIONS
from host.link.camera import Calibration
from host.sim.camera_render import (
    Lighting,
    RenderOptions,
    default_distractors,
    project,
    render_frame,
)

ROOT = Path(__file__).resolve().parents[2]  # the repository
CORNERS_M = [REFERENCE_POSITIONS[i] for i in (1, 2, 3, 4)]


def calibration() -> Calibration:
    return Calibration.from_points([project(x, y) for x, y in CORNERS_M], CORNERS_M)


def lawnmower(n: int, dt: float = 0.05) -> np.ndarray:
    """Positions of a robot sweeping the arena at 0.5 m/s (n samples)."""
    path, x, y, direction = [], -1.6, -1.25, 1.0
    for _ in range(n):
        path.append((x, y))
        x += direction * 0.5 * dt
        if not -1.65 < x < 2.05:
            direction, y = -direction, y + 0.3
    return np.array(path)


def options(k: int) -> RenderOptions:
    """Half the frames under the lab lights, half dimmer with a gradient (a lighting change)."""
    lighting = Lighting() if k % 2 == 0 else Lighting(gain=0.65, gradient=0.35,
                                                      gradient_angle_deg=30.0)
    return RenderOptions(blur_sigma_px=1.2, noise_sigma=4.0, lighting=lighting,
                         distractors=default_distractors())


def write_video(path: Path, positions: np.ndarray, fps: float = 20.0,
                headings: np.ndarray | None = None, marker_id: int | None = None) -> None:
    """An MJPEG video of the robot at `positions` (with `marker_id`: carrying that
    marker, turned to `headings`)."""
    rng = np.random.default_rng(11)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (1280, 720))
    assert writer.isOpened()
    for k, (x, y) in enumerate(positions):
        heading = float(headings[k]) if headings is not None else 0.0
        writer.write(render_frame(x, y, rng, options=options(k), heading_deg=heading,
                                  marker_id=marker_id))
    writer.release()
