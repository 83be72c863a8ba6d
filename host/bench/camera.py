"""`python -m host.bench camera`: tracker speed and accuracy on synthetic ceiling frames.

Renders frames of the 4.14 m x 2.86 m arena with known patch positions
(host.sim.camera_render: perspective, blur, noise, a lighting change, red
distractors), then times the tracker on one core at 1280x720 and measures its
position error against the truth, plus frames that show only distractors.
Targets: >= 200 frames/s, RMS error <= 4 mm, no detection on a distractor.
"""

from __future__ import annotations

import math
import os
import time

import cv2
import numpy as np
from tqdm import tqdm

from host.core.cli import make_parser
from host.core.sankhe2019 import REFERENCE_POSITIONS, WAP
from host.link.camera import Calibration, CameraTracker, PatchDetector
from host.sim.camera_render import (
    Distractor,
    Lighting,
    RenderOptions,
    default_distractors,
    project,
    render_frame,
)

TARGET_FPS = 200.0
TARGET_RMS_MM = 4.0
# Patch-sized lookalikes on top of the renderer's defaults: the hard cases.
LOOKALIKES = (Distractor(0.5, 0.4, "box", 0.12, 10.0), Distractor(-0.8, -0.5, "ring", 0.07),
              Distractor(1.4, 0.9, "disc", 0.02), Distractor(-1.2, 0.8, "disc", 0.16))


def _options(k: int, lookalikes: bool = False) -> RenderOptions:
    lighting = (Lighting() if k % 2 == 0
                else Lighting(gain=0.65, gradient=0.35, gradient_angle_deg=30.0 + k % 90))
    distractors = default_distractors() + (LOOKALIKES if lookalikes else ())
    return RenderOptions(blur_sigma_px=0.8 + 0.8 * (k % 3), noise_sigma=4.0,
                         lighting=lighting, distractors=distractors)


# Beyond the lab's conditions: dim light with a strong gradient, heavy defocus, noise.
HARSH = RenderOptions(blur_sigma_px=3.0, noise_sigma=8.0,
                      lighting=Lighting(gain=0.5, gradient=0.4, gradient_angle_deg=60.0),
                      distractors=default_distractors() + LOOKALIKES)


def _errors(calibration: Calibration, frames: list[np.ndarray], truth: np.ndarray
            ) -> tuple[list[float], int]:
    """Position errors of the frames with a trusted detection, and the gap count."""
    tracker = CameraTracker(calibration, wap=WAP)
    errors, gaps = [], 0
    for k, (frame, (x, y)) in enumerate(zip(frames, truth, strict=True)):
        sample, _ = tracker.track(k * 0.3, frame)
        if sample.quality > 0:
            errors.append(math.hypot(sample.x_m - x, sample.y_m - y))
        else:
            gaps += 1
    return errors, gaps


def _rms_mm(errors: list[float]) -> float:
    return 1000.0 * float(np.sqrt(np.mean(np.square(errors)))) if errors else math.inf


def _trajectory(n: int, rng: np.random.Generator) -> np.ndarray:
    """A lawnmower sweep at up to 0.5 m/s, 20 fps, covering the arena."""
    pts, x, y, dx, dy = [], -1.7, -1.3, 1.0, 0.25
    while len(pts) < n:
        pts.append((x + rng.normal(0, 0.002), y))
        x += dx * 0.5 / 20.0 * 6  # every 6th camera frame: more of the arena in n frames
        if not -1.75 < x < 2.15:  # turn at the edge, one lane over (back down at the top)
            dx = -dx
            dy = -dy if not -1.35 < y + dy < 1.3 else dy
            y += dy
    return np.array(pts)


def _pin_one_core() -> str:
    cv2.setNumThreads(1)
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"cpu {cpu}"
    except (AttributeError, OSError):
        return "cv2 1 thread"


def main(argv: list[str]) -> int:
    parser = make_parser("host.bench camera", __doc__)
    parser.add_argument("--frames", type=int, default=500, help="frames with the robot")
    parser.add_argument("--distractor-frames", type=int, default=100,
                        help="frames with only distractors in view")
    parser.add_argument("--harsh-frames", type=int, default=100,
                        help="frames under harsh conditions (dim, blurred, noisy)")
    parser.add_argument("--seed", type=int, default=2019)
    parser.add_argument("--repeats", "--repeat", type=int, default=3,
                        help="timing passes over the frames (--repeat: the old name)")
    args = parser.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    corners = [REFERENCE_POSITIONS[i] for i in (1, 2, 3, 4)]
    calibration = Calibration.from_points([project(x, y) for x, y in corners], corners)
    truth = _trajectory(args.frames, rng)
    frames = [render_frame(x, y, rng, options=_options(k), heading_deg=float(k * 23 % 360))
              for k, (x, y) in enumerate(tqdm(truth, desc="rendering", unit="frame"))]
    empty = [render_frame(50.0, 50.0, rng, options=_options(k, lookalikes=True))
             for k in tqdm(range(args.distractor_frames), desc="distractors", unit="frame")]

    harsh_truth = _trajectory(args.harsh_frames, rng)
    harsh = [render_frame(x, y, rng, options=HARSH)
             for x, y in tqdm(harsh_truth, desc="harsh", unit="frame")]

    core = _pin_one_core()
    errors, gaps = _errors(calibration, frames, truth)
    harsh_errors, harsh_gaps = _errors(calibration, harsh, harsh_truth)
    detector = PatchDetector(calibration)
    false_hits = sum(1 for f in empty if detector.detect(f))

    timer = CameraTracker(calibration, wap=WAP)
    start = time.perf_counter()
    for r in range(args.repeats):
        for k, frame in enumerate(frames):
            timer.track((r * len(frames) + k) * 0.3, frame)
    fps = args.repeats * len(frames) / (time.perf_counter() - start)

    err_mm = 1000.0 * np.array(errors) if errors else np.array([math.inf])
    rms = _rms_mm(errors)
    rows = [
        ("frames/s at 1280x720, one core", f"{fps:.0f}", f">= {TARGET_FPS:.0f}",
         fps >= TARGET_FPS),
        (f"RMS position error, {len(frames)} frames", f"{rms:.2f} mm", f"<= {TARGET_RMS_MM} mm",
         rms <= TARGET_RMS_MM),
        ("p95 / max position error", f"{np.percentile(err_mm, 95):.2f} / {err_mm.max():.2f} mm",
         "", None),
        ("frames without a detection", f"{gaps}/{len(frames)}", "0", gaps == 0),
        ("distractor-only frames with a detection", f"{false_hits}/{len(empty)}", "0",
         false_hits == 0),
        (f"harsh conditions: RMS error, {len(harsh)} frames",
         f"{_rms_mm(harsh_errors):.2f} mm", "", None),
        ("harsh conditions: frames without detection", f"{harsh_gaps}/{len(harsh)}", "", None),
    ]
    print(f"camera tracker benchmark (seed {args.seed}, {core}, OpenCV {cv2.__version__})")
    print(f"| {'measure':<42} | {'value':>16} | {'target':>9} |  ok |")
    print(f"|{'-' * 44}|{'-' * 18}|{'-' * 11}|-----|")
    for name, value, target, ok in rows:
        verdict = "-" if ok is None else ("yes" if ok else "NO")
        print(f"| {name:<42} | {value:>16} | {target:>9} | {verdict:>3} |")
    print("harsh conditions: gain 0.5 with a 40 % gradient, blur sigma 3 px, noise sigma 8 "
          "(informational)")
    return 0 if all(ok is not False for *_, ok in rows) else 1
