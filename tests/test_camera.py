"""The camera tracker (ArUco marker, red patch fallback) on synthetic ceiling-camera
frames with known positions and headings.

(The ≥500-frame acceptance run is `python -m host.bench camera`; this keeps to ~50.)
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from support.camera import CORNERS_M, ROOT, calibration, lawnmower, options, write_video

from host.core.sankhe2019 import WAP
from host.link.camera import (
    Calibration,
    CameraError,
    CameraTracker,
    PatchDetector,
    PatchTracker,
    TrackerConfig,
)
from host.link.frame_source import FrameSource
from host.link.marker import heading_from_corners
from host.sim.camera_render import (
    Distractor,
    RenderOptions,
    metre_to_pixel_homography,
    pixel_to_metre_homography,
    project,
    render_frame,
)


def test_calibration_from_four_corners_matches_the_camera():
    cal = calibration()
    assert np.allclose(cal.matrix, pixel_to_metre_homography(), atol=1e-9)
    u, v = project(0.3, -0.4)
    assert cal.to_metres(u, v) == pytest.approx((0.3, -0.4), abs=1e-9)
    assert Calibration.from_dict(json.loads(json.dumps(cal.to_dict()))) == cal
    with pytest.raises(CameraError, match="degenerate"):
        Calibration.from_points([(0, 0), (1, 1), (2, 2), (3, 3)], CORNERS_M)


@pytest.mark.slow
def test_tracker_error_on_synthetic_frames_is_within_4_mm():
    rng = np.random.default_rng(7)
    tracker = PatchTracker(calibration(), wap=WAP)
    errors = []
    for k, (x, y) in enumerate(lawnmower(300)[::6]):  # 50 frames across the arena
        frame = render_frame(x, y, rng, options=options(k), heading_deg=float(k * 37 % 360))
        sample, det = tracker.track(k * 0.3, frame)
        assert sample.quality > 0, f"no detection at ({x:.2f}, {y:.2f})"
        errors.append(math.hypot(sample.x_m - x, sample.y_m - y))
        assert det.distance_m == pytest.approx(math.hypot(x - WAP.x_m, y - WAP.y_m), abs=0.005)
    rms_mm = 1000 * math.sqrt(np.mean(np.square(errors)))
    assert rms_mm <= 4.0


def _angle_error(a: float, b: float) -> float:
    return (a - b + 180.0) % 360.0 - 180.0


@pytest.mark.slow
def test_marker_heading_and_position_on_synthetic_frames():
    """The acceptance figure at test size: heading RMS < 3 degrees, position as the patch's
    (<= 4 mm), through perspective, blur, noise and a lighting change."""
    rng = np.random.default_rng(12)
    tracker = CameraTracker(calibration(), TrackerConfig(marker_id=7), wap=WAP)
    heading_err, position_err = [], []
    for k, (x, y) in enumerate(lawnmower(300)[::6]):
        heading = float(k * 37 % 360) + 0.3
        frame = render_frame(x, y, rng, options=options(k), heading_deg=heading, marker_id=7)
        sample, det = tracker.track(k * 0.3, frame)
        assert sample.quality > 0, f"no detection at ({x:.2f}, {y:.2f})"
        assert (sample.heading_source, sample.marker_id) == ("marker", 7)
        heading_err.append(_angle_error(sample.heading_deg, heading))
        position_err.append(math.hypot(sample.x_m - x, sample.y_m - y))
        assert det.distance_m == pytest.approx(math.hypot(x - WAP.x_m, y - WAP.y_m), abs=0.005)
    assert math.sqrt(np.mean(np.square(heading_err))) < 3.0
    assert 1000 * math.sqrt(np.mean(np.square(position_err))) <= 4.0
    assert tracker.stats.markers == tracker.stats.detections == 50


def test_a_marker_jump_is_gated_and_counted_so():
    rng = np.random.default_rng(15)
    tracker = CameraTracker(calibration(), TrackerConfig(marker_id=7))
    opts = RenderOptions(distractors=())
    first, _ = tracker.track(0.0, render_frame(0.0, 0.0, rng, options=opts, marker_id=7))
    assert first.heading_source == "marker"
    jumped, _ = tracker.track(0.05, render_frame(1.5, 0.5, rng, options=opts, marker_id=7))
    assert jumped.quality == 0 and jumped.heading_source == "none"
    assert (tracker.stats.gated, tracker.stats.no_candidate) == (0, 1)  # out of the window
    tracker = CameraTracker(calibration(), TrackerConfig(marker_id=7, max_speed_mps=0.1))
    tracker.track(0.0, render_frame(0.0, 0.0, rng, options=opts, marker_id=7))
    near, _ = tracker.track(0.05, render_frame(0.05, 0.0, rng, options=opts, marker_id=7))
    assert near.quality == 0 and tracker.stats.gated == 1  # in the window, too fast


def test_another_robots_marker_is_not_followed():
    rng = np.random.default_rng(13)
    opts = RenderOptions(distractors=())
    frame = render_frame(0.4, -0.3, rng, options=opts, heading_deg=120.0, marker_id=3)
    mine = CameraTracker(calibration(), TrackerConfig(marker_id=7))
    sample, _ = mine.track(0.0, frame)  # marker 3 is not ours, and there is no red patch
    assert sample.quality == 0 and sample.heading_source == "none"
    anyone = CameraTracker(calibration())  # no id configured: the one marker in view
    sample, _ = anyone.track(0.0, frame)
    assert sample.marker_id == 3 and abs(_angle_error(sample.heading_deg, 120.0)) < 2.0


def test_patch_fallback_takes_its_heading_from_motion():
    """A robot with only the red patch: heading from its travel, flagged "motion", and
    "none" until it has moved far enough to tell."""
    rng = np.random.default_rng(14)
    tracker = CameraTracker(calibration())
    opts = RenderOptions(distractors=())
    path = [(0.02 * k, 0.0) for k in range(6)] + [(0.1, 0.02 * k) for k in range(1, 6)]
    samples = [tracker.track(0.1 * k, render_frame(x, y, rng, options=opts,
                                                   heading_deg=33.0))[0]
               for k, (x, y) in enumerate(path)]
    assert all(s.quality > 0 and s.marker_id is None for s in samples)
    assert [s.heading_source for s in samples[:2]] == ["none", "none"]  # 2 cm: too little
    assert math.isnan(samples[0].heading_deg)
    assert all(s.heading_source == "motion" for s in samples[2:])
    assert abs(_angle_error(samples[5].heading_deg, 0.0)) < 5.0  # driving along +x
    assert abs(_angle_error(samples[-1].heading_deg, 90.0)) < 5.0  # then along +y


def test_heading_from_corners_follows_the_frame_not_the_pixels():
    square = np.array([[-1, 1], [1, 1], [1, -1], [-1, -1]], dtype=float)  # top edge at +y
    assert heading_from_corners(square) == pytest.approx(90.0)
    turned = square @ np.array([[0, -1], [1, 0]], dtype=float).T  # 90 deg counter-clockwise
    assert heading_from_corners(turned) == pytest.approx(180.0)
    mirrored = square * [1, -1]  # a calibration whose y axis is flipped: top edge at -y
    assert heading_from_corners(mirrored) == pytest.approx(270.0)


@pytest.mark.slow
def test_distractors_alone_are_never_detected():
    rng = np.random.default_rng(8)
    detector = PatchDetector(calibration())
    extra = (Distractor(0.5, 0.4, "box", 0.12, 10.0),  # patch-sized square
             Distractor(-0.8, -0.5, "ring", 0.07),  # patch-sized ring
             Distractor(1.4, 0.9, "disc", 0.02),  # a small red dot
             Distractor(-1.2, 0.8, "disc", 0.16))  # a large red disc
    for k in range(6):
        opts = options(k)
        opts = RenderOptions(opts.blur_sigma_px, opts.noise_sigma, True,
                             tuple(opts.distractors) + extra, opts.lighting)
        frame = render_frame(50.0, 50.0, rng, options=opts)  # robot outside the view
        assert detector.detect(frame) == []


def test_a_jump_faster_than_the_robot_is_a_gap_not_a_guess():
    rng = np.random.default_rng(9)
    tracker = PatchTracker(calibration())
    opts = RenderOptions(distractors=())
    first, _ = tracker.track(0.0, render_frame(0.0, 0.0, rng, options=opts))
    assert first.quality > 0
    # 0.05 s later the "robot" is 1 m away: the camera glitched (or saw something else).
    jumped, _ = tracker.track(0.05, render_frame(1.0, 0.0, rng, options=opts))
    assert jumped.quality == 0 and math.isnan(jumped.x_m) and math.isnan(jumped.y_m)
    assert tracker.stats.gated == 1
    # Back where it can be: trusted again.
    back, _ = tracker.track(0.10, render_frame(0.02, 0.0, rng, options=opts))
    assert back.quality > 0 and back.x_m == pytest.approx(0.02, abs=0.004)


def test_empty_frames_and_two_lookalike_patches_at_start_are_gaps():
    rng = np.random.default_rng(10)
    tracker = PatchTracker(calibration())
    empty, _ = tracker.track(0.0, render_frame(50.0, 50.0, rng))
    assert empty.quality == 0 and math.isnan(empty.x_m)
    twin = RenderOptions(distractors=(Distractor(1.0, 0.5, "disc", 0.06, bgr=(40, 30, 205)),))
    ambiguous, _ = tracker.track(0.05, render_frame(-1.0, -0.5, rng, options=twin))
    assert ambiguous.quality == 0 and tracker.stats.ambiguous == 1




@pytest.mark.slow
def test_video_file_source_and_headless_calibrate(tmp_path):
    video = tmp_path / "ceiling.avi"
    positions = lawnmower(20)
    write_video(video, positions)
    frames = list(FrameSource(str(video), realtime=False).frames())
    assert len(frames) == 20
    assert [t for t, _ in frames][:3] == pytest.approx([0.0, 0.05, 0.1])
    points = [f"{u:.3f},{v:.3f}" for u, v in (project(x, y) for x, y in CORNERS_M)]
    out = tmp_path / "calibration.json"
    run = subprocess.run([sys.executable, "-m", "host.collect", "calibrate", "--camera",
                          str(video), "--points", *points, "--out", str(out)],
                         cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    cal = Calibration.from_dict(json.loads(out.read_text())["calibration"])
    assert np.allclose(cal.matrix, pixel_to_metre_homography(), atol=1e-5)
    assert cal.image_size == (1280, 720)
    assert (tmp_path / "calibration.png").is_file()  # the preview to check by eye
    # Through MJPEG compression the tracker still finds every frame.
    tracker = PatchTracker(cal)
    errs = [math.hypot(s.x_m - x, s.y_m - y)
            for (t, f), (x, y) in zip(frames, positions, strict=True)
            for s in [tracker.track(t, f)[0]]]
    assert max(errs) < 0.01


def test_bad_camera_inputs_are_clear_errors(tmp_path):
    with pytest.raises(CameraError, match="no such video file"):
        FrameSource(str(tmp_path / "missing.avi"))
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"not a video")
    with pytest.raises(CameraError, match="cannot open"):
        FrameSource(str(junk))
    run = subprocess.run([sys.executable, "-m", "host.collect", "calibrate", "--points",
                          "1,2", "3,4", "5,6", "x"], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 2 and run.stderr.startswith("host.collect: error: pixel point 'x'")


def test_homography_is_a_real_perspective():
    """Guard for the accuracy test: the renderer's mapping is not a mere affine scale."""
    hom = metre_to_pixel_homography()
    assert abs(hom[2, 0]) + abs(hom[2, 1]) > 1e-4
