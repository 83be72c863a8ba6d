"""`python -m host.bench camera`: tracker speed and accuracy on synthetic ceiling frames.

Renders frames of the 4.14 m x 2.86 m arena with known robot positions and headings
(host.sim.camera_render: perspective, blur, noise, a lighting change, red
distractors), once with the red patch and once with the ArUco marker (id 7, the one
the tracker follows), then times the tracker on one core at 1280x720 and measures its
position and heading error against the truth, plus frames that show only distractors.
Targets: >= 200 frames/s, position RMS <= 4 mm, marker heading RMS < 3 degrees, no
detection on a distractor.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
from tqdm import tqdm

from host.core.cli import make_parser
from host.core.sankhe2019 import REFERENCE_POSITIONS, WAP
from host.link.camera import Calibration, CameraTracker, PatchDetector, TrackerConfig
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
TARGET_HEADING_RMS_DEG = 3.0
MARKER_ID = 7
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


@dataclass
class Errors:
    """A tracker's errors over the frames it trusted, and the frames it did not."""

    position_m: list[float] = field(default_factory=list)
    heading_deg: list[float] = field(default_factory=list)
    gaps: int = 0
    fps: float = math.nan


def _errors(calibration: Calibration, frames: list[np.ndarray], truth: np.ndarray,
            headings: np.ndarray | None = None, config: TrackerConfig | None = None
            ) -> Errors:
    """Position (and, given the true headings, marker heading) errors frame by frame."""
    tracker = CameraTracker(calibration, config or TrackerConfig(), wap=WAP)
    out = Errors()
    for k, (frame, (x, y)) in enumerate(zip(frames, truth, strict=True)):
        sample, _ = tracker.track(k * 0.3, frame)
        if sample.quality == 0:
            out.gaps += 1
            continue
        out.position_m.append(math.hypot(sample.x_m - x, sample.y_m - y))
        if headings is not None:
            out.heading_deg.append((sample.heading_deg - headings[k] + 180.0) % 360.0 - 180.0)
    return out


def _fps(calibration: Calibration, frames: list[np.ndarray], repeats: int,
         config: TrackerConfig) -> float:
    timer = CameraTracker(calibration, config, wap=WAP)
    start = time.perf_counter()
    for r in range(repeats):
        for k, frame in enumerate(frames):
            timer.track((r * len(frames) + k) * 0.3, frame)
    return repeats * len(frames) / (time.perf_counter() - start)


def _rms(errors: list[float]) -> float:
    """RMS of the errors (NaN ones, a heading-less frame, count as infinitely wrong)."""
    return float(np.sqrt(np.mean(np.square(errors)))) if errors else math.inf


def _rms_mm(errors: list[float]) -> float:
    return 1000.0 * _rms(errors)


def _trajectory(n: int, rng: np.random.Generator) -> np.ndarray:
    """A lawnmower sweep at up to 0.5 m/s, 20 fps, covering the arena."""
    pts: list[tuple[float, float]] = []
    x, y, dx, dy = -1.7, -1.3, 1.0, 0.25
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
    parser.add_argument("--marker-frames", type=int, default=500,
                        help="frames with the robot carrying the ArUco marker")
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
    marker_truth = _trajectory(args.marker_frames, rng)
    marker_headings = rng.uniform(0.0, 360.0, len(marker_truth))
    marker_frames = [render_frame(x, y, rng, options=_options(k),
                                  heading_deg=float(marker_headings[k]), marker_id=MARKER_ID)
                     for k, (x, y) in enumerate(tqdm(marker_truth, desc="markers",
                                                     unit="frame"))]
    harsh_markers = [render_frame(x, y, rng, options=HARSH, heading_deg=float(h),
                                  marker_id=MARKER_ID)
                     for (x, y), h in zip(harsh_truth, marker_headings, strict=False)]

    core = _pin_one_core()
    follow = TrackerConfig(marker_id=MARKER_ID)
    patch = _errors(calibration, frames, truth, config=follow)
    harsh_patch = _errors(calibration, harsh, harsh_truth, config=follow)
    marker = _errors(calibration, marker_frames, marker_truth, marker_headings, follow)
    harsh_marker = _errors(calibration, harsh_markers, harsh_truth[:len(harsh_markers)],
                           marker_headings[:len(harsh_markers)], follow)
    detector = PatchDetector(calibration)
    false_hits = sum(1 for f in empty if detector.detect(f))
    any_marker = CameraTracker(calibration).markers
    false_markers = sum(1 for f in empty
                        if any_marker.detect(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY)))
    patch.fps = _fps(calibration, frames, args.repeats, follow)
    marker.fps = _fps(calibration, marker_frames, args.repeats, follow)

    rows = _rows(patch, harsh_patch, marker, harsh_marker, len(frames), len(marker_frames),
                 len(harsh), false_hits, false_markers, len(empty))
    print(f"camera tracker benchmark (seed {args.seed}, {core}, OpenCV {cv2.__version__})")
    print(f"| {'measure':<46} | {'value':>18} | {'target':>9} |  ok |")
    print(f"|{'-' * 48}|{'-' * 20}|{'-' * 11}|-----|")
    for name, value, target, ok in rows:
        verdict = "-" if ok is None else ("yes" if ok else "NO")
        print(f"| {name:<46} | {value:>18} | {target:>9} | {verdict:>3} |")
    print("harsh conditions: gain 0.5 with a 40 % gradient, blur sigma 3 px, noise sigma 8 "
          "(informational)")
    return 0 if all(ok is not False for *_, ok in rows) else 1


Row = tuple[str, str, str, bool | None]


def _rows(patch: Errors, harsh_patch: Errors, marker: Errors, harsh_marker: Errors,
          n_patch: int, n_marker: int, n_harsh: int, false_hits: int, false_markers: int,
          n_empty: int) -> list[Row]:
    err_mm = 1000.0 * np.array(patch.position_m) if patch.position_m else np.array([math.inf])
    rms = _rms_mm(patch.position_m)
    marker_rms = _rms_mm(marker.position_m)
    heading_rms = _rms(marker.heading_deg)
    head = np.abs(marker.heading_deg) if marker.heading_deg else np.array([math.inf])
    return [
        ("patch: frames/s at 1280x720, one core", f"{patch.fps:.0f}", f">= {TARGET_FPS:.0f}",
         patch.fps >= TARGET_FPS),
        (f"patch: RMS position error, {n_patch} frames", f"{rms:.2f} mm",
         f"<= {TARGET_RMS_MM} mm", rms <= TARGET_RMS_MM),
        ("patch: p95 / max position error",
         f"{np.percentile(err_mm, 95):.2f} / {err_mm.max():.2f} mm", "", None),
        ("patch: frames without a detection", f"{patch.gaps}/{n_patch}", "0", patch.gaps == 0),
        ("marker: frames/s at 1280x720, one core", f"{marker.fps:.0f}",
         f">= {TARGET_FPS:.0f}", marker.fps >= TARGET_FPS),
        (f"marker: RMS position error, {n_marker} frames", f"{marker_rms:.2f} mm",
         f"<= {TARGET_RMS_MM} mm", marker_rms <= TARGET_RMS_MM),
        (f"marker: RMS heading error, {n_marker} frames", f"{heading_rms:.2f} deg",
         f"< {TARGET_HEADING_RMS_DEG:g} deg", heading_rms < TARGET_HEADING_RMS_DEG),
        ("marker: p95 / max heading error",
         f"{np.percentile(head, 95):.2f} / {head.max():.2f} deg", "", None),
        ("marker: frames without a detection", f"{marker.gaps}/{n_marker}", "0",
         marker.gaps == 0),
        ("distractor-only frames with a detection", f"{false_hits}/{n_empty}", "0",
         false_hits == 0),
        ("distractor-only frames with a marker", f"{false_markers}/{n_empty}", "0",
         false_markers == 0),
        (f"harsh: patch RMS error, {n_harsh} frames", f"{_rms_mm(harsh_patch.position_m):.2f} mm",
         "", None),
        ("harsh: patch frames without detection", f"{harsh_patch.gaps}/{n_harsh}", "", None),
        ("harsh: marker RMS position / heading error",
         f"{_rms_mm(harsh_marker.position_m):.2f} mm / {_rms(harsh_marker.heading_deg):.2f} deg",
         "", None),
        ("harsh: marker frames without detection", f"{harsh_marker.gaps}/{n_harsh}", "", None),
    ]
