"""ArUco markers on the robots: the printed marker, and its position and heading in a frame.

Each robot carries one marker of `MARKER_DICTIONARY` (4x4 data bits inside a one-cell
black border, so six cells a side), `MARKER_SIDE_M` across the black border's outer
edge, in a white margin of `MARKER_QUIET_CELLS` cell, flat on top of the robot with the
marker's top edge (as `cv2.aruco.generateImageMarker` draws it) towards the robot's
front and its centre where the red patch's would be. Its id tells robots apart.

Geometry is done in the arena frame, never in pixels: each of the four detected corners
is mapped through the calibration's pixel -> metre homography, the position is their
mean and the heading the direction of the marker's top edge seen from its bottom edge
(averaged with its left-to-right direction turned a quarter, so all four corners
count). The camera's perspective therefore does not bend the angle. The heading is in
degrees, [0, 360), counter-clockwise from the arena's +x axis towards +y.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

MARKER_DICTIONARY = "DICT_4X4_50"
MARKER_SIDE_M = 0.20  # the black border's outer edge
MARKER_CELLS = 6  # 4 data bits + 1 border cell on each side
MARKER_QUIET_CELLS = 1  # white around the border: the detector needs the contrast
MARKER_SIDE_TOLERANCE = 0.2  # a marker this far off the printed size is not ours
MARKER_IDS = range(50)  # the dictionary's markers


def parse_marker_map(raw: object, where: str) -> dict[int, int]:
    """{target node id: marker id} from a calibration file's `markers` object
    ({"5": 7}: node 5 carries marker 7); ValueError naming `where` otherwise."""
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: markers is not an object of node id -> marker id")
    out: dict[int, int] = {}
    for node, marker in raw.items():
        if not (isinstance(node, str) and node.isascii() and node.isdigit() and len(node) < 10):
            raise ValueError(f"{where}: markers key {node!r} is not a node id")
        if isinstance(marker, bool) or not isinstance(marker, int) or marker not in MARKER_IDS:
            raise ValueError(f"{where}: marker {marker!r} of node {node} is not an id of "
                             f"{MARKER_DICTIONARY} (0..{MARKER_IDS[-1]})")
        if marker in out.values():
            raise ValueError(f"{where}: marker {marker} is given to two nodes")
        out[int(node)] = marker
    return out


def dictionary() -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, MARKER_DICTIONARY))


def marker_image(marker_id: int, cell_px: int = 40) -> np.ndarray:
    """The marker to print, with its white margin (uint8, white 255, black 0)."""
    inner = cv2.aruco.generateImageMarker(dictionary(), marker_id, MARKER_CELLS * cell_px,
                                          borderBits=1)
    margin = MARKER_QUIET_CELLS * cell_px
    return cv2.copyMakeBorder(inner, margin, margin, margin, margin, cv2.BORDER_CONSTANT,
                              value=255)


@dataclass(frozen=True)
class MarkerFix:
    """One marker found in a frame, in the arena frame."""

    marker_id: int
    u_px: float  # image position of its centre
    v_px: float
    x_m: float
    y_m: float
    heading_deg: float
    side_m: float  # mean edge length, as measured


def heading_from_corners(corners_m: np.ndarray) -> float:
    """Heading (degrees, [0, 360)) of a marker from its corners in metres, in
    ArUco's order: top-left, top-right, bottom-right, bottom-left."""
    tl, tr, br, bl = np.asarray(corners_m, dtype=np.float64).reshape(4, 2)
    forward = (tl + tr - br - bl) / 2.0
    right = (tr + br - tl - bl) / 2.0
    # "right" turned a quarter towards "forward": the sign follows the frame's
    # handedness (a calibration may mirror the arena), so both count the same way.
    side = 1.0 if right[0] * forward[1] - right[1] * forward[0] >= 0 else -1.0
    v = forward + side * np.array([-right[1], right[0]])
    return math.degrees(math.atan2(v[1], v[0])) % 360.0


class MarkerDetector:
    """Finds the robots' markers in one frame (or a window of it); no memory."""

    def __init__(self, to_metres: Callable[[np.ndarray], np.ndarray],
                 side_m: float = MARKER_SIDE_M) -> None:
        self.to_metres = to_metres  # (N, 2) pixels -> (N, 2) metres
        self.side_m = side_m
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        # A blurred frame flips a few bits; the printed size (and id) rule out
        # the false markers that full correction lets through.
        params.errorCorrectionRate = 1.0
        self._detector = cv2.aruco.ArucoDetector(dictionary(), params)

    def detect(self, gray: np.ndarray, origin: tuple[int, int] = (0, 0)) -> list[MarkerFix]:
        """Markers in `gray` (a grey frame, or a window of one whose top-left pixel is
        `origin` in the full frame) of the printed size."""
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return []
        found = []
        for quad, marker_id in zip(corners, ids.ravel(), strict=True):
            px = quad.reshape(4, 2).astype(np.float64) + np.asarray(origin, dtype=np.float64)
            metres = self.to_metres(px)
            side = float(np.mean(np.hypot(*(metres - np.roll(metres, -1, axis=0)).T)))
            if abs(side / self.side_m - 1.0) > MARKER_SIDE_TOLERANCE:
                continue
            u, v = px.mean(axis=0)
            x, y = metres.mean(axis=0)
            found.append(MarkerFix(int(marker_id), float(u), float(v), float(x), float(y),
                                   heading_from_corners(metres), side))
        return found
