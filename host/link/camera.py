"""Camera ground truth: where the robot is, in metres, and which way it faces, frame by frame.

A ceiling camera looks down on the arena. Each robot carries an ArUco marker
(host.link.marker: its id tells robots apart, its corners give the heading) or,
the fallback, a red circular patch (position only):

0. The marker: searched in a window around the robot's last trusted place (the
   whole frame until there is one; while the patch is followed, once a second),
   mapped corner by corner through the homography; position and heading from
   the marker, `heading_source` "marker".
   A marker of another id than the one followed, or of another size, is ignored.
1. Without a marker, the red patch: detected in a 4x downscaled copy (cheap):
   red in HSV is two hue ranges (it wraps around 0/180), a morphological opening
   removes speckle, and blobs far from the patch's size are dropped.
2. Each survivor is measured in a full-resolution window: it must be about the
   patch's size *at its place in the image* (the scale comes from the
   homography, so perspective does not break the limit), round (enclosing-
   circle fill and radial spread) and solid (no ring); its centroid is the
   moment centroid of the red pixels, which is sub-pixel. Its heading is the
   direction the robot moved in over the last second (`heading_source`
   "motion": the travel direction, which is the front only when driving
   forwards), none until it has moved far enough.
3. Either way the position is gated: one further from the last trusted one
   than the robot can drive in the elapsed time (the authors' camera data has
   such jumps) is rejected.

A frame with no trusted detection is reported as a gap (quality 0), never as
a guess.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numpy as np

from host.core.camera_file import CameraSample
from host.core.errors import WifiDistanceError
from host.core.session import Point
from host.link.marker import MARKER_SIDE_M, MarkerDetector, MarkerFix

PATCH_RADIUS_M = 0.06  # the printed red disc on the robot
ROI_SMOOTH_SIGMA_PX = 1.0


class CameraError(WifiDistanceError, OSError):
    """A camera source that cannot be opened, or a calibration that is unusable."""


# --- calibration ------------------------------------------------------------------------


def _apply(hom: np.ndarray, points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    mapped = np.column_stack([pts, np.ones(len(pts))]) @ hom.T
    return mapped[:, :2] / mapped[:, 2:3]


@dataclass(frozen=True)
class Calibration:
    """Pixel -> metre homography of the patch plane, from four arena-corner points."""

    pixel_points: tuple[tuple[float, float], ...]  # (u, v) of each corner in the image
    world_points: tuple[tuple[float, float], ...]  # the same corners in metres
    homography: tuple[tuple[float, ...], ...]  # 3x3, [x, y, 1] ~ H [u, v, 1]
    image_size: tuple[int, int] | None = None  # (width, height) it was picked on

    @classmethod
    def from_points(cls, pixel_points: Sequence[Sequence[float]],
                    world_points: Sequence[Sequence[float]],
                    image_size: tuple[int, int] | None = None) -> Calibration:
        px = np.asarray(pixel_points, dtype=np.float64).reshape(-1, 2)
        world = np.asarray(world_points, dtype=np.float64).reshape(-1, 2)
        if len(px) != 4 or len(world) != 4:
            raise CameraError(f"calibration needs 4 pixel and 4 world points, got "
                              f"{len(px)} and {len(world)}")
        hom = cv2.getPerspectiveTransform(px.astype(np.float32), world.astype(np.float32))
        if not np.all(np.isfinite(hom)) or abs(np.linalg.det(hom)) < 1e-12:
            raise CameraError("calibration points are degenerate (three on a line?)")
        # getPerspectiveTransform works in float32 inputs; refine in float64 via DLT.
        hom = _dlt_homography(px, world)
        def pairs(a: np.ndarray) -> tuple[tuple[float, float], ...]:
            return tuple((float(u), float(v)) for u, v in a.tolist())

        return cls(pairs(px), pairs(world), tuple(tuple(float(v) for v in row)
                                                   for row in hom.tolist()), image_size)

    @property
    def matrix(self) -> np.ndarray:
        return np.array(self.homography, dtype=np.float64)

    def to_metres(self, u: float, v: float) -> tuple[float, float]:
        x, y = _apply(self.matrix, np.array([[u, v]]))[0]
        return float(x), float(y)

    def to_pixels(self, x_m: float, y_m: float) -> tuple[float, float]:
        u, v = _apply(np.linalg.inv(self.matrix), np.array([[x_m, y_m]]))[0]
        return float(u), float(v)

    def pixels_per_metre(self, u: float, v: float) -> float:
        """Local image scale at (u, v): sqrt of the area ratio of the mapping."""
        d = 0.5
        pts = _apply(self.matrix, np.array([[u - d, v], [u + d, v], [u, v - d], [u, v + d]]))
        jac = np.column_stack([pts[1] - pts[0], pts[3] - pts[2]])  # metres per pixel
        return float(1.0 / math.sqrt(abs(np.linalg.det(jac))))

    def to_dict(self) -> dict[str, Any]:
        return {"pixel_points": [list(p) for p in self.pixel_points],
                "world_points": [list(p) for p in self.world_points],
                "homography_pixel_to_metre": [list(r) for r in self.homography],
                "image_size": list(self.image_size) if self.image_size else None}

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> Calibration:
        try:
            size = raw.get("image_size")
            return cls.from_points(raw["pixel_points"], raw["world_points"],
                                   tuple(size) if size else None)
        except (KeyError, TypeError, ValueError) as exc:
            raise CameraError(f"not a camera calibration: {exc}") from exc


def _dlt_homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Exact homography through four point pairs, in float64 (normalised DLT)."""
    def normaliser(p: np.ndarray) -> np.ndarray:
        c = p.mean(axis=0)
        s = math.sqrt(2) / max(np.mean(np.hypot(*(p - c).T)), 1e-12)
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1]])

    ts, td = normaliser(src), normaliser(dst)
    a = []
    for (x, y), (u, v) in zip(_apply(ts, src), _apply(td, dst), strict=True):
        a.append([-x, -y, -1, 0, 0, 0, u * x, u * y, u])
        a.append([0, 0, 0, -x, -y, -1, v * x, v * y, v])
    _, _, vt = np.linalg.svd(np.array(a))
    hom = np.linalg.inv(td) @ vt[-1].reshape(3, 3) @ ts
    return hom / hom[2, 2]


# --- detection --------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackerConfig:
    patch_radius_m: float = PATCH_RADIUS_M
    max_speed_mps: float = 1.0  # faster apparent motion is a glitch, not the robot
    gate_slack_m: float = 0.03  # allowance on top of max_speed * dt
    downscale: int = 4  # detection runs on an image this many times smaller
    # Red in OpenCV HSV (hue 0..179): both ends of the hue circle.
    hue_low_max: int = 10
    hue_high_min: int = 165
    sat_min: int = 110
    val_min: int = 45
    area_ratio: tuple[float, float] = (0.45, 1.9)  # blob area / expected patch area
    # Circularity as area / area of the smallest enclosing circle (1 for a disc,
    # 2/pi for a square) and the spread of the outline's radii (std / mean: 0 for
    # a disc, ~0.1 for a square). On pixel outlines these two separate a blurred
    # disc from a patch-sized square far better than 4 pi A / P^2 does.
    min_circularity: float = 0.80
    max_radial_spread: float = 0.065
    min_solidity: float = 0.85  # red pixels / pixels inside the outline (a ring fails)
    # The marker: which one to follow (None: any, while only one is in view), whether
    # to look for one at all (a patch-only robot saves the search).
    marker_id: int | None = None
    markers: bool = True
    marker_side_m: float = MARKER_SIDE_M
    # While the robot is followed by its red patch, the marker is looked for at most this
    # often (the search would double the patch's cost per frame).
    marker_retry_s: float = 1.0
    # The patch's heading from motion: the direction from the trusted position at
    # least `motion_min_m` back along the track, no older than `motion_window_s`.
    motion_min_m: float = 0.03
    motion_window_s: float = 1.0


@dataclass(frozen=True)
class Detection:
    u_px: float
    v_px: float
    x_m: float
    y_m: float
    quality: float  # (0, 1]: how round and solid the blob was (1 for a marker)
    distance_m: float | None = None  # to the WAP, when the tracker knows it
    heading_deg: float = math.nan  # arena frame, see host.core.camera_file.CameraSample
    marker_id: int | None = None  # set when the position came from a marker
    heading_source: str = "none"

    @classmethod
    def of_marker(cls, fix: MarkerFix) -> Detection:
        return cls(fix.u_px, fix.v_px, fix.x_m, fix.y_m, 1.0, None, fix.heading_deg,
                   fix.marker_id, "marker")


def _red_mask(hsv: np.ndarray, cfg: TrackerConfig) -> np.ndarray:
    low = cv2.inRange(hsv, (0, cfg.sat_min, cfg.val_min), (cfg.hue_low_max, 255, 255))
    high = cv2.inRange(hsv, (cfg.hue_high_min, cfg.sat_min, cfg.val_min), (179, 255, 255))
    return cv2.bitwise_or(low, high)


_OPEN_KERNEL = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))


class PatchDetector:
    """Finds red-patch candidates in one frame; no memory between frames."""

    def __init__(self, calibration: Calibration, config: TrackerConfig | None = None) -> None:
        self.calibration = calibration
        self.config = config or TrackerConfig()
        self._scale_cache: dict[tuple[int, int], float] = {}

    def _expected_radius_px(self, u: float, v: float) -> float:
        key = (int(u) // 32, int(v) // 32)  # the scale varies slowly across the image
        ppm = self._scale_cache.get(key)
        if ppm is None:
            ppm = self.calibration.pixels_per_metre(key[0] * 32 + 16, key[1] * 32 + 16)
            self._scale_cache[key] = ppm
        return self.config.patch_radius_m * ppm

    def detect(self, frame: np.ndarray) -> list[Detection]:
        cfg = self.config
        k = cfg.downscale
        h, w = frame.shape[:2]
        small = cv2.resize(frame, (w // k, h // k), interpolation=cv2.INTER_AREA)
        mask = _red_mask(cv2.cvtColor(small, cv2.COLOR_BGR2HSV), cfg)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _OPEN_KERNEL)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        found = []
        for contour in contours:
            x, y, bw, bh = cv2.boundingRect(contour)
            centre = ((x + bw / 2) * k, (y + bh / 2) * k)
            radius = self._expected_radius_px(*centre)
            # Coarse size check in the small image before the full-resolution work.
            small_area = float(bw * bh) * k * k
            if not (0.3 * math.pi * radius**2 < small_area < 4.0 * math.pi * radius**2):
                continue
            det = self._refine(frame, centre, radius)
            if det is not None:
                found.append(det)
        return found

    def _refine(self, frame: np.ndarray, centre: tuple[float, float], radius: float
                ) -> Detection | None:
        """Measure one candidate at full resolution; None when it is not the patch."""
        cfg = self.config
        h, w = frame.shape[:2]
        half = int(math.ceil(2.0 * radius)) + 2
        u0, v0 = max(0, int(centre[0]) - half), max(0, int(centre[1]) - half)
        u1, v1 = min(w, int(centre[0]) + half + 1), min(h, int(centre[1]) + half + 1)
        # A light blur before thresholding: sensor noise would fray the outline and
        # spoil the roundness measures; it is symmetric, so the centroid stays put.
        roi = cv2.GaussianBlur(frame[v0:v1, u0:u1], (0, 0), ROI_SMOOTH_SIGMA_PX)
        mask = _red_mask(cv2.cvtColor(roi, cv2.COLOR_BGR2HSV), cfg)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _OPEN_KERNEL)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return None
        contour = max(contours, key=cv2.contourArea)
        # A blob that touches the window's edge is bigger than a patch (or cut off).
        x, y, bw, bh = cv2.boundingRect(contour)
        if x == 0 or y == 0 or x + bw >= roi.shape[1] or y + bh >= roi.shape[0]:
            if not (u0 == 0 or v0 == 0 or u1 == w or v1 == h):
                return None
        outline_area = cv2.contourArea(contour)
        if outline_area <= 0:
            return None
        expected = math.pi * radius**2
        if not (cfg.area_ratio[0] <= outline_area / expected <= cfg.area_ratio[1]):
            return None
        roundness, spread = _roundness(contour, outline_area)
        filled = np.zeros_like(mask)
        cv2.drawContours(filled, [contour], -1, 255, thickness=cv2.FILLED)
        inside = filled > 0
        solidity = float(np.count_nonzero(mask[inside])) / max(1, int(np.count_nonzero(inside)))
        if (roundness < cfg.min_circularity or spread > cfg.max_radial_spread
                or solidity < cfg.min_solidity):
            return None
        blob = np.where(inside, mask, 0)
        m = cv2.moments(blob, binaryImage=True)
        if m["m00"] <= 0:
            return None
        u = u0 + m["m10"] / m["m00"]
        v = v0 + m["m01"] / m["m00"]
        x_m, y_m = self.calibration.to_metres(u, v)
        return Detection(u, v, x_m, y_m, quality=round(min(roundness, solidity), 3))


def _roundness(contour: np.ndarray, area: float) -> tuple[float, float]:
    """(enclosing-circle fill, radial spread) of an outline; see TrackerConfig."""
    _, enclosing_r = cv2.minEnclosingCircle(contour)
    fill = area / (math.pi * enclosing_r**2) if enclosing_r > 0 else 0.0
    m = cv2.moments(contour)
    pts = contour[:, 0, :].astype(np.float64)
    radii = np.hypot(pts[:, 0] - m["m10"] / m["m00"], pts[:, 1] - m["m01"] / m["m00"])
    return float(min(1.0, fill)), float(radii.std() / max(radii.mean(), 1e-9))


# --- tracking over time -----------------------------------------------------------------


@dataclass
class TrackerStats:
    frames: int = 0
    detections: int = 0  # frames with a trusted position
    markers: int = 0  # of which from a marker (the rest from the red patch)
    no_candidate: int = 0
    ambiguous: int = 0  # several patch-like blobs and none clearly the robot
    gated: int = 0  # rejected as a jump faster than the robot can move

    @property
    def detection_rate(self) -> float:
        return self.detections / self.frames if self.frames else 0.0


@dataclass
class CameraTracker:
    """Frame-by-frame positions and headings with the speed gate; every frame yields a
    sample. The marker first, the red patch when no marker is found (see the module)."""

    calibration: Calibration
    config: TrackerConfig = field(default_factory=TrackerConfig)
    wap: Point | None = None
    stats: TrackerStats = field(default_factory=TrackerStats)

    def __post_init__(self) -> None:
        self.detector = PatchDetector(self.calibration, self.config)
        hom = self.calibration.matrix
        self.markers = MarkerDetector(lambda px: _apply(hom, px), self.config.marker_side_m)
        self._last: tuple[float, float, float] | None = None  # t, x, y of last trusted
        self._last_px: tuple[float, float] | None = None
        self._recent: list[tuple[float, float, float]] = []  # trusted (t, x, y), last second
        self._on_patch = False  # the last trusted fix came from the red patch
        self._marker_tried = -math.inf  # when the marker was last searched for

    def track(self, t_s: float, frame: np.ndarray) -> tuple[CameraSample, Detection | None]:
        self.stats.frames += 1
        chosen, marker_miss = self._choose(t_s, self._find_markers(t_s, frame))
        if chosen is None:
            chosen, patch_miss = self._choose(t_s, self.detector.detect(frame))
            if chosen is not None:
                chosen = self._with_motion_heading(t_s, chosen)
            else:  # why: the patch's reason, unless there was no patch but a marker
                miss = marker_miss if patch_miss == "no_candidate" else patch_miss
                setattr(self.stats, miss, getattr(self.stats, miss) + 1)
                return CameraSample(t_s, math.nan, math.nan, 0.0), None
        else:
            self.stats.markers += 1
        self.stats.detections += 1
        self._remember(t_s, chosen)
        if self.wap is not None:
            chosen = replace(chosen, distance_m=math.hypot(chosen.x_m - self.wap.x_m,
                                                           chosen.y_m - self.wap.y_m))
        return CameraSample(t_s, chosen.x_m, chosen.y_m, chosen.quality, chosen.heading_deg,
                            chosen.marker_id, chosen.heading_source), chosen

    def _find_markers(self, t_s: float, frame: np.ndarray) -> list[Detection]:
        """Markers of the followed id (any id without one), in the window the robot can
        have reached since its last trusted place (the whole frame before one)."""
        cfg = self.config
        if not cfg.markers or (self._on_patch and t_s - self._marker_tried < cfg.marker_retry_s):
            return []
        self._marker_tried = t_s
        h, w = frame.shape[:2]
        u0, v0, u1, v1 = 0, 0, w, h
        if self._last is not None and self._last_px is not None:
            reach_m = (cfg.max_speed_mps * max(0.0, t_s - self._last[0]) + cfg.gate_slack_m
                       + cfg.marker_side_m)  # its half-diagonal with the margin, about
            half = int(math.ceil(reach_m * self.calibration.pixels_per_metre(*self._last_px)))
            u, v = int(self._last_px[0]), int(self._last_px[1])
            u0, v0 = max(0, u - half), max(0, v - half)
            u1, v1 = min(w, u + half + 1), min(h, v + half + 1)
        gray = cv2.cvtColor(frame[v0:v1, u0:u1], cv2.COLOR_BGR2GRAY)
        return [Detection.of_marker(f) for f in self.markers.detect(gray, (u0, v0))
                if cfg.marker_id is None or f.marker_id == cfg.marker_id]

    def _with_motion_heading(self, t_s: float, det: Detection) -> Detection:
        """The patch's heading: the direction from the newest trusted position at least
        motion_min_m behind it, within motion_window_s; none if it has not moved so far."""
        cfg = self.config
        for t0, x0, y0 in reversed(self._recent):
            if t_s - t0 > cfg.motion_window_s:
                break
            if math.hypot(det.x_m - x0, det.y_m - y0) >= cfg.motion_min_m:
                heading = math.degrees(math.atan2(det.y_m - y0, det.x_m - x0)) % 360.0
                return replace(det, heading_deg=heading, heading_source="motion")
        return det

    def _remember(self, t_s: float, det: Detection) -> None:
        self._on_patch = det.marker_id is None
        self._last = (t_s, det.x_m, det.y_m)
        self._last_px = (det.u_px, det.v_px)
        self._recent.append(self._last)
        horizon = t_s - self.config.motion_window_s
        while self._recent and self._recent[0][0] < horizon:
            self._recent.pop(0)

    def _choose(self, t_s: float, candidates: list[Detection]
                ) -> tuple[Detection | None, str]:
        """(the candidate that is the robot, "") or (None, why not: the TrackerStats
        counter "no_candidate", "ambiguous" or "gated")."""
        if not candidates:
            return None, "no_candidate"
        if self._last is None:
            if len(candidates) > 1:
                return None, "ambiguous"  # no history to tell them apart: wait
            return candidates[0], ""
        t0, x0, y0 = self._last
        reach = self.config.max_speed_mps * max(0.0, t_s - t0) + self.config.gate_slack_m
        near = [c for c in candidates if math.hypot(c.x_m - x0, c.y_m - y0) <= reach]
        if not near:
            return None, "gated"
        return min(near, key=lambda c: math.hypot(c.x_m - x0, c.y_m - y0)), ""


PatchTracker = CameraTracker  # the name from before the marker
