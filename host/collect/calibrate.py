"""`python -m host.collect calibrate`: the camera's pixel -> metre homography.

The four reference nodes stand at the arena's corners, so their positions in
the layout are the world points; a person marks the same four corners in a
camera frame (click them in order, node 1 first) or, headless, passes their
pixel coordinates with --points. The result is a JSON file that `record
--calibration` stores in session.json, plus a preview image with the corners
and the arena outline drawn, to check by eye. `--marker NODE=ID` (repeatable)
records which ArUco marker each target robot carries; the recorder follows the
first target's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from host.core.session import ROLE_REFERENCE, ROLE_TARGET, NodeInfo
from host.link.camera import Calibration, CameraError
from host.link.frame_source import FrameSource
from host.link.marker import MARKER_DICTIONARY, MARKER_IDS, marker_image, parse_marker_map


def corner_world_points(nodes: list[NodeInfo]) -> list[tuple[float, float]]:
    """The reference nodes' positions in node-id order: the calibration's world points."""
    refs = sorted((n for n in nodes if n.role == ROLE_REFERENCE and n.x_m is not None),
                  key=lambda n: n.node_id)
    if len(refs) != 4:
        raise CameraError(f"calibration needs exactly 4 placed reference nodes, layout has "
                          f"{len(refs)}")
    return [(float(n.x_m), float(n.y_m)) for n in refs]  # type: ignore[arg-type]


def parse_points(texts: list[str]) -> list[tuple[float, float]]:
    points = []
    for text in texts:
        try:
            u, v = (float(p) for p in text.split(","))
        except ValueError:
            raise CameraError(f"pixel point {text!r} is not U,V") from None
        points.append((u, v))
    if len(points) != 4:
        raise CameraError(f"--points takes 4 pixel points U,V (nodes 1..4), got {len(points)}")
    return points


def parse_marker_flags(texts: list[str] | None, nodes: list[NodeInfo]) -> dict[int, int]:
    """{node id: marker id} from --marker NODE=ID flags, each node a target of the layout
    and each id a marker of the dictionary, none twice."""
    raw: dict[str, int] = {}
    for text in texts or []:
        node, _, marker = text.partition("=")
        if not (node.strip().isdigit() and marker.strip().isdigit()):
            raise CameraError(f"--marker {text!r} is not NODE=ID (e.g. 0=7)")
        if node.strip() in raw:
            raise CameraError(f"--marker: node {node.strip()} is given twice")
        raw[str(int(node))] = int(marker)
    try:
        markers = parse_marker_map(raw, "--marker")
    except ValueError as exc:
        raise CameraError(str(exc)) from None
    targets = {n.node_id for n in nodes if n.role == ROLE_TARGET}
    for node_id in markers:
        if node_id not in targets:
            raise CameraError(f"--marker: node {node_id} is not a target in the layout "
                              f"(targets {sorted(targets)})")
    return markers


def write_marker_png(marker_id: int, out: Path) -> Path:
    """The printable marker with its white margin (100 px a cell) as a PNG."""
    if marker_id not in MARKER_IDS:
        raise CameraError(f"marker {marker_id} is not an id of {MARKER_DICTIONARY} "
                          f"(0..{MARKER_IDS[-1]})")
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), marker_image(marker_id, cell_px=100)):
        raise CameraError(f"{out}: cannot write a PNG there")
    return out


def first_frame(camera: str) -> np.ndarray:
    source = FrameSource(camera, realtime=False)
    try:
        for _, frame in source.frames():
            return frame
    finally:
        source.close()
    raise CameraError(f"camera {camera}: delivered no frame")


def pick_points(frame: np.ndarray) -> list[tuple[float, float]]:
    """Let a person click the four corners (needs an OpenCV build with a GUI)."""
    clicks: list[tuple[float, float]] = []

    def on_mouse(event: int, u: int, v: int, *_: object) -> None:
        if event == cv2.EVENT_LBUTTONDOWN and len(clicks) < 4:
            clicks.append((float(u), float(v)))

    title = "click the corners of reference nodes 1, 2, 3, 4 (Esc cancels)"
    try:
        cv2.namedWindow(title)
        cv2.setMouseCallback(title, on_mouse)
        while len(clicks) < 4:
            shown = frame.copy()
            for k, (u, v) in enumerate(clicks):
                cv2.drawMarker(shown, (int(u), int(v)), (0, 255, 0), cv2.MARKER_CROSS, 20, 2)
                cv2.putText(shown, str(k + 1), (int(u) + 8, int(v) - 8),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 255, 0), 2)
            cv2.imshow(title, shown)
            if cv2.waitKey(30) == 27:
                raise CameraError("calibration cancelled")
        cv2.destroyWindow(title)
    except cv2.error as exc:
        raise CameraError("this OpenCV build has no GUI (opencv-python-headless): pass the "
                          "corners with --points U,V U,V U,V U,V") from exc
    return clicks


def draw_preview(frame: np.ndarray, calibration: Calibration) -> np.ndarray:
    """The frame with the picked corners and the arena outline re-projected."""
    shown = frame.copy()
    world = np.array(calibration.world_points)
    outline = [calibration.to_pixels(*p) for p in world[[0, 1, 3, 2]]]
    cv2.polylines(shown, [np.round(outline).astype(np.int32)], True, (0, 255, 0), 2)
    for k, (u, v) in enumerate(calibration.pixel_points):
        cv2.drawMarker(shown, (int(round(u)), int(round(v))), (255, 0, 255),
                       cv2.MARKER_CROSS, 24, 2)
        cv2.putText(shown, f"node {k + 1}", (int(u) + 10, int(v) - 10),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 0, 255), 2)
    return shown


@dataclass(frozen=True)
class CalibrationResult:
    calibration: Calibration
    preview: Path | None  # the PNG drawn from the camera's first frame, if there was one
    note: str | None  # why there is no preview (the camera could not be read), if so


def calibrate(camera: str | None, points: list[str] | None, nodes: list[NodeInfo],
              out: Path, markers: dict[int, int] | None = None) -> CalibrationResult:
    """Build the calibration, write it as JSON to `out` (and a preview next to it).

    With --points the camera is optional: its first frame, if it can be read, gives the
    image size (which `record` checks) and the preview; if it cannot, the calibration is
    written without them."""
    frame, note = None, None
    if points:
        pixel = parse_points(points)
        if camera is not None:
            try:
                frame = first_frame(camera)
            except CameraError as exc:
                note = (f"no preview and no image size check: {exc} (the calibration "
                        "comes from --points alone)")
    elif camera is not None:
        frame = first_frame(camera)
        pixel = pick_points(frame)
    else:
        raise CameraError("calibrate needs --camera SRC (to click corners) or --points")
    size = (int(frame.shape[1]), int(frame.shape[0])) if frame is not None else None
    calibration = Calibration.from_points(pixel, corner_world_points(nodes), size)
    out.parent.mkdir(parents=True, exist_ok=True)
    content: dict[str, object] = {"camera": camera, "calibration": calibration.to_dict()}
    if markers:
        content["markers"] = {str(k): v for k, v in sorted(markers.items())}
    out.write_text(json.dumps(content, indent=2) + "\n")
    preview = None
    if frame is not None:
        preview = out.with_suffix(".png")
        cv2.imwrite(str(preview), draw_preview(frame, calibration))
    return CalibrationResult(calibration, preview, note)
