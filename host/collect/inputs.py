"""What a recording needs before its first byte is written: the layout, the camera and
its calibration, the port (probed: is it a coordinator?), and the session.json they
describe. Each is refused with a one-line error before the session directory exists."""

from __future__ import annotations

import json
import socket
from dataclasses import dataclass
from pathlib import Path

from host.collect.rebuild import hello_fields
from host.core.defaults import TICK_S
from host.core.errors import WifiDistanceError
from host.core.roles import ROLE_TARGET
from host.core.sankhe2019 import WAP, layout_nodes
from host.core.session import META_FILE, RAW_FILE, NodeInfo, Point, SessionMeta, read_layout
from host.link.camera import Calibration, CameraError, CameraTracker, TrackerConfig
from host.link.frame_source import FrameSource
from host.link.marker import MARKER_DICTIONARY, MARKER_SIDE_M, parse_marker_map
from host.link.protocol import Hello
from host.link.replay import ReplaySource
from host.link.serial_port import SerialSource
from host.link.source import Clock
from host.link.sources import open_source


class RecordError(WifiDistanceError, ValueError):
    """Input the recorder refuses (one-line message, exit code 2)."""


def load_layout(path: Path | None) -> tuple[Point, list[NodeInfo]]:
    """WAP and nodes from a layout JSON (the `wap` and `nodes` fields of session.json),
    or the paper's layout."""
    if path is None:
        return WAP, layout_nodes()
    # The same checks as session.json's (finite positions, unique ids, known roles), so
    # the recorder never writes a session every other tool refuses.
    meta = read_layout(path)
    return meta.wap, meta.nodes


def load_calibration(path: Path) -> tuple[Calibration, dict[int, int]]:
    """The homography and the {target node id: ArUco marker id} map (`calibrate --marker`;
    empty if the file has none) of a calibration file."""
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RecordError(f"calibration {path}: unreadable ({exc})") from exc
    if not isinstance(raw, dict):
        raise RecordError(f"calibration {path}: not a JSON object")
    try:
        markers = parse_marker_map(raw.get("markers", {}), f"calibration {path}")
    except ValueError as exc:
        raise RecordError(str(exc)) from None
    return Calibration.from_dict(raw.get("calibration", raw)), markers


def followed_marker(markers: dict[int, int], nodes: list[NodeInfo] | tuple[NodeInfo, ...]
                    ) -> int | None:
    """The marker of the robot the camera follows: the first target's, if the map names
    it (None: whichever single marker is in view)."""
    targets = [n.node_id for n in nodes if n.role == ROLE_TARGET]
    unknown = sorted(set(markers) - set(targets))
    if unknown:
        raise RecordError(f"markers name node(s) {unknown}, which are not targets in the "
                          f"layout (targets {targets})")
    return markers.get(targets[0]) if targets else None


def prepare_out(out: Path) -> None:
    if (out / RAW_FILE).exists() or (out / META_FILE).exists():
        raise RecordError(f"{out} already holds a session; record into a new directory")
    if out.exists() and not out.is_dir():
        raise RecordError(f"{out} exists and is not a directory")


@dataclass(frozen=True)
class CameraInput:
    source: FrameSource
    tracker: CameraTracker
    calibration: Calibration
    spec: str
    markers: dict[int, int]  # target node id -> ArUco marker id

    def meta(self) -> dict[str, object]:
        """What session.json's `camera` records of it."""
        return {"source": self.spec, "calibration": self.calibration.to_dict(),
                "fps": self.source.fps,
                "marker": {"dictionary": MARKER_DICTIONARY, "side_m": MARKER_SIDE_M,
                           "followed": self.tracker.config.marker_id,
                           "by_node": {str(k): v for k, v in sorted(self.markers.items())}}}


def open_camera(camera: str | None, calibration_path: Path | None, clock: Clock,
                wap: Point, nodes: list[NodeInfo] | None = None) -> CameraInput | None:
    if camera is None:
        return None
    if calibration_path is None:
        raise RecordError("--camera needs --calibration FILE (make one with "
                          "`python -m host.collect calibrate`)")
    calibration, markers = load_calibration(calibration_path)
    config = TrackerConfig(marker_id=followed_marker(markers, nodes or layout_nodes()))
    try:
        source = FrameSource(camera, clock=clock, size=calibration.image_size)
        size = source.frame_size()
    except CameraError as exc:
        raise RecordError(str(exc)) from exc
    if calibration.image_size is not None and size != tuple(calibration.image_size):
        source.close()
        raise RecordError(f"camera {camera} delivers {size[0]}x{size[1]} frames but "
                          f"{calibration_path} was made on {calibration.image_size[0]}x"
                          f"{calibration.image_size[1]}: calibrate again")
    return CameraInput(source, CameraTracker(calibration, config, wap=wap), calibration,
                       camera, markers)


@dataclass(frozen=True)
class Inputs:
    """Everything opened and checked before a byte is written to disk."""

    source: SerialSource | ReplaySource
    hello: Hello | None
    camera: CameraInput | None
    wap: Point
    nodes: tuple[NodeInfo, ...]


def open_inputs(port: str | None, baud: int, speed: float | None, layout: Path | None,
                camera: str | None, calibration: Path | None, clock: Clock) -> Inputs:
    """Layout, camera and port, each refused with a one-line error if unusable."""
    wap, nodes = load_layout(layout)
    try:
        cam = open_camera(camera, calibration, clock, wap, nodes)
    except CameraError as exc:
        raise RecordError(str(exc)) from exc
    source = open_source(port, baud=baud, clock=clock, speed=speed)
    try:
        source.open()
        hello = source.probe()
    except BaseException:
        source.close()
        if cam is not None:
            cam.source.close()
        raise
    return Inputs(source, hello, cam, wap, tuple(nodes))


def session_meta(name: str, inputs: Inputs, started_utc: str, baud: int) -> SessionMeta:
    """session.json as it stands when recording starts."""
    cam = inputs.camera
    return SessionMeta(
        name=name, source="collect", tick_s=TICK_S,
        wap=inputs.wap, nodes=list(inputs.nodes), started_utc=started_utc,
        host=socket.gethostname(),
        firmware=hello_fields(inputs.hello) if inputs.hello else {},
        camera=cam.meta() if cam else {},
        extra={"port": inputs.source.description, "baud": baud})
