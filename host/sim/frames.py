"""Rendered ceiling-camera frame sequences with their true positions and headings.

`python -m host.sim frames --out DIR` writes frame_00000.png ... plus
frames.csv (frame, t_s, x_m, y_m, heading_deg, u_px, v_px); `--out video.mp4`
writes the video plus video.csv next to it. `--marker ID` puts that ArUco
marker on the robot instead of the red patch.
Either way a homography.json holds the pixel→metre calibration, so a tracker
test can compare its output with the truth in metres.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from host.sim.camera_render import (
    FRAME_SIZE,
    Lighting,
    RenderOptions,
    default_distractors,
    pixel_to_metre_homography,
    project,
    render_frame,
)
from host.sim.generate import rng_for
from host.sim.motion import make_trajectory
from host.sim.scenario import Scenario

VIDEO_SUFFIXES = (".mp4", ".avi")


def _lighting_at(k: int, count: int, change: bool) -> Lighting:
    """Even lighting for the first half, a darker, graded light for the second."""
    if change and k >= count // 2:
        return Lighting(gain=0.7, gradient=0.35, gradient_angle_deg=25.0)
    return Lighting()


def render_sequence(scenario: Scenario, out: Path, count: int, seed: int,
                    speed_mps: float = 0.3, distractors: bool = True,
                    lighting_change: bool = True, progress: bool = True,
                    marker_id: int | None = None) -> Path:
    """Render `count` frames at 20 fps of a robot on a smooth random path (carrying the
    red patch, or marker `marker_id`); returns the CSV of the truth."""
    motion = replace(scenario.motion, pattern="random", speed_mps=speed_mps, step_m=0.0)
    fps = scenario.camera.fps
    duration = count / fps + 1.0
    trajectory = make_trajectory(motion, duration, rng_for(seed, "frames-motion"))
    t = np.arange(count) / fps
    xy = trajectory.position(t)
    heading = trajectory.heading_deg(t)
    video = out.suffix.lower() in VIDEO_SUFFIXES
    folder = out.parent if video else out
    folder.mkdir(parents=True, exist_ok=True)
    csv_path = out.with_suffix(".csv") if video else out / "frames.csv"
    writer = None
    if video:
        fourcc = cv2.VideoWriter.fourcc(*("mp4v" if out.suffix.lower() == ".mp4" else "MJPG"))
        writer = cv2.VideoWriter(str(out), fourcc, fps, FRAME_SIZE)
        if not writer.isOpened():
            raise OSError(f"{out}: OpenCV cannot write this video format")
    rng = rng_for(seed, "frames-noise")
    base = RenderOptions(distractors=default_distractors() if distractors else ())
    rows = ["frame,t_s,x_m,y_m,heading_deg,u_px,v_px"]
    try:
        for k in tqdm(range(count), desc="frames", disable=not progress):
            options = replace(base, lighting=_lighting_at(k, count, lighting_change))
            img = render_frame(float(xy[k, 0]), float(xy[k, 1]), rng, options=options,
                               heading_deg=float(heading[k]), marker_id=marker_id)
            if writer is not None:
                writer.write(img)
            else:
                cv2.imwrite(str(folder / f"frame_{k:05d}.png"), img)
            u, v = project(float(xy[k, 0]), float(xy[k, 1]))
            rows.append(f"{k},{t[k]:.4f},{xy[k, 0]:.5f},{xy[k, 1]:.5f},"
                        f"{heading[k] % 360.0:.2f},{u:.3f},{v:.3f}")
    finally:
        if writer is not None:
            writer.release()
    csv_path.write_text("\n".join(rows) + "\n")
    (folder / "homography.json").write_text(json.dumps(
        {"pixel_to_metre": pixel_to_metre_homography().tolist(), "size": list(FRAME_SIZE),
         "fps": fps}, indent=2) + "\n")
    return csv_path
