"""Synthetic ceiling-camera frames of the arena with the robot's red patch or ArUco marker.

The tracker (`host.link.camera`) is tested on these frames: each is rendered from a
known patch position through a pinhole camera that hangs above the arena,
slightly tilted and rotated, so the pixel-to-metre mapping is a genuine
perspective homography. Everything a real camera adds that the tracker must
survive is here: defocus blur, sensor noise, a lighting change (gain and a
gradient across the image) and red distractors that are not the patch. A robot
carries either the red patch or (with `marker_id`) the printed ArUco marker of
`host.link.marker`, drawn through the same homography at its heading, so the
real detector reads it.

Coordinates: metres in the arena frame (the authors' camera frame, WAP at
(0, 1.376)), on the plane of the patch (the top of the robot). Pixels: (u, v)
with u to the right and v down, origin at the top-left pixel's centre.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from host.link.marker import MARKER_CELLS, MARKER_QUIET_CELLS, MARKER_SIDE_M, marker_image

FRAME_SIZE = (1280, 720)  # (width, height) in pixels
PATCH_RADIUS_M = 0.06  # the red circular patch on top of the robot
ROBOT_RADIUS_M = 0.17  # the robot's dark body around the patch
ARENA_CORNERS_M = ((-1.868, -1.476), (2.28, -1.476), (2.28, 1.376), (-1.868, 1.376))

_PATCH_BGR = (40, 30, 205)  # a saturated red, as a printed patch photographs
_ROBOT_BGR = (45, 45, 50)
_FLOOR_BGR = (150, 155, 160)
_LINE_BGR = (235, 235, 235)
_INK_BGR = (30, 30, 30)  # the marker's black, as printed ink photographs
_PAPER_BGR = (225, 225, 225)
_MARKER_SUPERSAMPLE = 4  # the marker is warped at 4x and averaged down (anti-aliasing)
_CIRCLE_POINTS = 72  # polygon vertices for a projected circle (sub-pixel smooth)
_SUBPIXEL_BITS = 4  # cv2 fixed-point drawing: 1/16 pixel


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera above the arena, looking down.

    Defaults put the whole arena in a 1280x720 frame at about 200 px/m with a
    few degrees of tilt and roll, so straight lines stay straight but the scale
    changes across the image (perspective).
    """

    centre_m: tuple[float, float] = (0.206, 0.17)  # ground point below the camera
    height_m: float = 2.55  # camera above the patch plane
    focal_px: float = 500.0
    tilt_deg: float = 4.0  # rotation about the image x axis
    roll_deg: float = 2.5  # rotation about the optical axis
    size: tuple[int, int] = FRAME_SIZE


@dataclass(frozen=True)
class Distractor:
    """A red object in view that is not the patch.

    kind: "disc" (radius size_m), "box" (square of side size_m, rotated by
    angle_deg) or "ring" (annulus of outer radius size_m): things the tracker's
    size and circularity limits must reject.
    """

    x_m: float
    y_m: float
    kind: str = "box"
    size_m: float = 0.25
    angle_deg: float = 0.0
    bgr: tuple[int, int, int] = (35, 35, 190)


@dataclass(frozen=True)
class Lighting:
    """Brightness: a global gain and a linear gradient (fraction per image width)."""

    gain: float = 1.0
    gradient: float = 0.0
    gradient_angle_deg: float = 0.0


@dataclass(frozen=True)
class RenderOptions:
    blur_sigma_px: float = 1.0
    noise_sigma: float = 3.0  # sensor noise, grey levels
    draw_arena: bool = True
    distractors: Sequence[Distractor] = field(default_factory=tuple)
    lighting: Lighting = field(default_factory=Lighting)


def _rotation(tilt_deg: float, roll_deg: float) -> np.ndarray:
    """World-to-camera rotation for a camera looking down (-z) with small tilt and roll."""
    t, r = np.radians(tilt_deg), np.radians(roll_deg)
    # Looking straight down: camera x = world x, camera y = -world y, camera z = -world z.
    down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    tilt = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    roll = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    return roll @ tilt @ down


def metre_to_pixel_homography(camera: CameraModel | None = None) -> np.ndarray:
    """3x3 H with [u, v, 1] ~ H [x_m, y_m, 1] on the patch plane."""
    camera = camera or CameraModel()
    w, h = camera.size
    k = np.array([[camera.focal_px, 0.0, (w - 1) / 2.0],
                  [0.0, camera.focal_px, (h - 1) / 2.0],
                  [0.0, 0.0, 1.0]])
    rot = _rotation(camera.tilt_deg, camera.roll_deg)
    position = np.array([camera.centre_m[0], camera.centre_m[1], camera.height_m])
    translation = -rot @ position
    # A point (x, y, 0) maps to K (x r1 + y r2 + t).
    hom = k @ np.column_stack([rot[:, 0], rot[:, 1], translation])
    return hom / hom[2, 2]


def pixel_to_metre_homography(camera: CameraModel | None = None) -> np.ndarray:
    """3x3 H with [x_m, y_m, 1] ~ H [u, v, 1]: the calibration session.json stores."""
    inv = np.linalg.inv(metre_to_pixel_homography(camera))
    return inv / inv[2, 2]


def apply_homography(hom: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map (N, 2) points through a 3x3 homography."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    mapped = np.column_stack([pts, np.ones(len(pts))]) @ hom.T
    return mapped[:, :2] / mapped[:, 2:3]


def project(x_m: float, y_m: float, camera: CameraModel | None = None) -> tuple[float, float]:
    """Pixel (u, v) of a point on the patch plane."""
    u, v = apply_homography(metre_to_pixel_homography(camera), np.array([[x_m, y_m]]))[0]
    return float(u), float(v)


def _fill_metric_polygon(img: np.ndarray, hom: np.ndarray, pts_m: np.ndarray,
                         bgr: tuple[int, int, int]) -> None:
    px = apply_homography(hom, pts_m)
    fixed = np.round(px * (1 << _SUBPIXEL_BITS)).astype(np.int32)
    cv2.fillPoly(img, [fixed], bgr, lineType=cv2.LINE_AA, shift=_SUBPIXEL_BITS)


def _circle_m(x_m: float, y_m: float, radius_m: float) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, _CIRCLE_POINTS, endpoint=False)
    return np.column_stack([x_m + radius_m * np.cos(a), y_m + radius_m * np.sin(a)])


def _draw_distractor(img: np.ndarray, hom: np.ndarray, d: Distractor) -> None:
    if d.kind == "disc":
        _fill_metric_polygon(img, hom, _circle_m(d.x_m, d.y_m, d.size_m), d.bgr)
    elif d.kind == "ring":
        _fill_metric_polygon(img, hom, _circle_m(d.x_m, d.y_m, d.size_m), d.bgr)
        _fill_metric_polygon(img, hom, _circle_m(d.x_m, d.y_m, 0.6 * d.size_m), _FLOOR_BGR)
    elif d.kind == "box":
        a = np.radians(d.angle_deg)
        half = d.size_m / 2.0
        corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        _fill_metric_polygon(img, hom, corners @ rot.T + [d.x_m, d.y_m], d.bgr)
    else:
        raise ValueError(f"unknown distractor kind {d.kind!r} (disc, box, ring)")


def _background(size: tuple[int, int], hom: np.ndarray, draw_arena: bool) -> np.ndarray:
    w, h = size
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = _FLOOR_BGR
    if draw_arena:
        corners = apply_homography(hom, np.array(ARENA_CORNERS_M))
        fixed = np.round(corners * (1 << _SUBPIXEL_BITS)).astype(np.int32)
        cv2.polylines(img, [fixed], True, _LINE_BGR, 3, cv2.LINE_AA, _SUBPIXEL_BITS)
    return img


def _apply_lighting(img: np.ndarray, lighting: Lighting) -> np.ndarray:
    h, w = img.shape[:2]
    a = np.radians(lighting.gradient_angle_deg)
    u = (np.arange(w) - w / 2.0) / w
    v = (np.arange(h) - h / 2.0) / w
    ramp = 1.0 + lighting.gradient * (np.cos(a) * u[None, :] + np.sin(a) * v[:, None])
    scale = (lighting.gain * ramp).astype(np.float32)[:, :, None]
    return img.astype(np.float32) * scale


def _draw_marker(img: np.ndarray, hom: np.ndarray, x_m: float, y_m: float,
                 heading_deg: float, marker_id: int) -> None:
    """The printed marker (with its white margin) flat on the robot, its top edge
    towards `heading_deg`: warped at 4x resolution, then averaged down to pixels."""
    cell_px = 16
    picture = marker_image(marker_id, cell_px)
    n = picture.shape[0]
    cells = MARKER_CELLS + 2 * MARKER_QUIET_CELLS
    half = MARKER_SIDE_M / MARKER_CELLS * cells / 2.0
    step = 2.0 * half / n  # metres per picture pixel
    a = np.radians(heading_deg)
    # picture pixel (i right, j down) -> robot frame (forward, left) -> arena -> frame.
    to_robot = np.array([[0.0, -step, half - step / 2], [-step, 0.0, half - step / 2],
                         [0.0, 0.0, 1.0]])
    to_arena = np.array([[np.cos(a), -np.sin(a), x_m], [np.sin(a), np.cos(a), y_m],
                         [0.0, 0.0, 1.0]])
    to_frame = hom @ to_arena @ to_robot
    outline = apply_homography(to_frame, np.array([[-0.5, -0.5], [n - 0.5, -0.5],
                                                   [n - 0.5, n - 0.5], [-0.5, n - 0.5]]))
    h, w = img.shape[:2]
    u0, v0 = np.maximum(np.floor(outline.min(axis=0)).astype(int) - 2, 0)
    u1, v1 = np.minimum(np.ceil(outline.max(axis=0)).astype(int) + 3, (w, h))
    if u1 <= u0 or v1 <= v0:
        return  # out of view
    k = _MARKER_SUPERSAMPLE
    # Frame pixel u covers supersampled pixels k(u - u0) .. k(u - u0) + k - 1.
    to_super = np.array([[k, 0.0, -k * u0 + (k - 1) / 2], [0.0, k, -k * v0 + (k - 1) / 2],
                         [0.0, 0.0, 1.0]]) @ to_frame
    size = (int(u1 - u0) * k, int(v1 - v0) * k)
    shade = cv2.warpPerspective(picture.astype(np.float32) / 255.0, to_super, size,
                                flags=cv2.INTER_LINEAR, borderValue=0.0)
    cover = cv2.warpPerspective(np.ones_like(picture, dtype=np.float32), to_super, size,
                                flags=cv2.INTER_LINEAR, borderValue=0.0)
    down = (int(u1 - u0), int(v1 - v0))
    shade = cv2.resize(shade, down, interpolation=cv2.INTER_AREA)[:, :, None]
    cover = cv2.resize(cover, down, interpolation=cv2.INTER_AREA)[:, :, None]
    ink, paper = np.array(_INK_BGR, np.float32), np.array(_PAPER_BGR, np.float32)
    roi = img[v0:v1, u0:u1].astype(np.float32)
    # `shade` is already weighted by coverage (0 outside), so ink fills the rest.
    printed = ink * cover + (paper - ink) * shade
    img[v0:v1, u0:u1] = np.clip(np.rint(roi * (1.0 - cover) + printed), 0, 255).astype(np.uint8)


def render_frame(x_m: float, y_m: float, rng: np.random.Generator, *,
                 camera: CameraModel | None = None,
                 options: RenderOptions | None = None,
                 heading_deg: float = 0.0, marker_id: int | None = None) -> np.ndarray:
    """One BGR uint8 frame (height, width, 3) with the robot centred on (x_m, y_m).

    The robot carries the red patch, or with `marker_id` that ArUco marker, turned to
    `heading_deg` (the arena-frame convention of host.link.marker). `rng` draws the
    sensor noise, so the same generator state gives the same frame. The patch's (or
    marker's) centre projects exactly to `project(x_m, y_m, camera)`.
    """
    camera = camera or CameraModel()
    options = options or RenderOptions()
    hom = metre_to_pixel_homography(camera)
    img = _background(camera.size, hom, options.draw_arena)
    for d in options.distractors:
        _draw_distractor(img, hom, d)
    _fill_metric_polygon(img, hom, _circle_m(x_m, y_m, ROBOT_RADIUS_M), _ROBOT_BGR)
    if marker_id is not None:
        _draw_marker(img, hom, x_m, y_m, heading_deg, marker_id)
    else:
        # A light stripe on the body shows the heading (and is not red).
        a = np.radians(heading_deg)
        nose = np.array([[x_m + 0.10 * np.cos(a), y_m + 0.10 * np.sin(a)]])
        nose_circle = _circle_m(float(nose[0, 0]), float(nose[0, 1]), 0.025)
        _fill_metric_polygon(img, hom, nose_circle, (200, 200, 200))
        _fill_metric_polygon(img, hom, _circle_m(x_m, y_m, PATCH_RADIUS_M), _PATCH_BGR)
    frame = _apply_lighting(img, options.lighting)
    if options.blur_sigma_px > 0:
        frame = cv2.GaussianBlur(frame, (0, 0), options.blur_sigma_px)
    if options.noise_sigma > 0:
        noise = rng.standard_normal(frame.shape, dtype=np.float32)
        frame += np.float32(options.noise_sigma) * noise
    return np.clip(np.rint(frame), 0, 255).astype(np.uint8)


def default_distractors() -> tuple[Distractor, ...]:
    """Red things around the arena: a box, a large disc, a ring and a small dot."""
    return (
        Distractor(-2.35, 0.9, "box", 0.30, 20.0),
        Distractor(2.75, -0.9, "disc", 0.20),
        Distractor(-2.4, -1.2, "ring", 0.12),
        Distractor(2.7, 1.2, "disc", 0.015),
    )
