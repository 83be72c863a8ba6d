"""`python -m host.collect record`: coordinator stream + camera track -> a session.

Nothing recorded may be lost: every chunk read from the port goes to raw.bin in
its own write() the moment it arrives (fsync at least once a second), camera
rows are flushed as they are tracked, and the derived tick table is written
only at the end (and can always be rebuilt from raw.bin). Bad input (no such
port, not a coordinator, an unreadable camera) is refused before the session
directory is created.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TextIO

from host.collect.rebuild import hello_fields, rebuild_session
from host.core.errors import WifiDistanceError
from host.core.sankhe2019 import WAP, layout_nodes
from host.core.session import (
    CAMERA_FILE,
    META_FILE,
    RAW_FILE,
    NodeInfo,
    Point,
    SessionError,
    SessionMeta,
    write_meta,
)
from host.link.camera import Calibration, CameraError, FrameSource, PatchTracker
from host.link.detect import DEFAULT_BAUD
from host.link.protocol import Hello, Status
from host.link.rawlog import RawLogWriter
from host.link.replay import ReplaySource
from host.link.serial_port import SerialSource
from host.link.source import Clock, Item, LinkEvent, StreamDecoder, monotonic_clock
from host.link.sources import open_source
from host.link.ticks import DEFAULT_TICK_S

STATUS_INTERVAL_S = 1.0
STATUS_INTERVAL_NOT_TTY_S = 10.0  # a log file does not need a line every second


class RecordError(WifiDistanceError, ValueError):
    """Input the recorder refuses (one-line message, exit code 2)."""


@dataclass
class RecordOptions:
    out: Path
    port: str | None = None  # path, glob, pyserial URL, raw.bin, or None (auto-detect)
    baud: int = DEFAULT_BAUD
    layout: Path | None = None
    camera: str | None = None
    calibration: Path | None = None
    duration_s: float | None = None
    speed: float | None = 1.0  # replay sources only
    name: str | None = None
    quiet: bool = False
    status_interval_s: float | None = None  # None: 1 s on a terminal, 10 s into a log


@dataclass
class RecordSummary:
    out: Path
    duration_s: float
    serial_bytes: int
    frames_ok: int
    readings_per_node: dict[int, int]
    seq_gaps: dict[int, int]
    crc_failures: int
    port_losses: int
    camera_frames: int
    camera_detections: int
    ticks: int | None
    stopped_by: str

    def lines(self) -> list[str]:
        per_node = ", ".join(f"{k}: {v}" for k, v in sorted(self.readings_per_node.items()))
        gaps = sum(self.seq_gaps.values())
        out = [f"recorded {self.out} ({self.stopped_by}) in {self.duration_s:.1f} s",
               f"  serial: {self.serial_bytes} bytes, {self.frames_ok} frames, "
               f"readings per node {{{per_node}}}",
               f"  lost: {gaps} readings (sequence gaps), {self.crc_failures} damaged frames, "
               f"{self.port_losses} port losses"]
        if self.camera_frames:
            rate = 100.0 * self.camera_detections / self.camera_frames
            out.append(f"  camera: {self.camera_frames} frames, {rate:.1f}% with a detection")
        out.append(f"  ticks.csv: {self.ticks} rows" if self.ticks is not None
                   else "  ticks.csv: not derived (run `python -m host.collect rebuild`)")
        return out


def load_layout(path: Path | None) -> tuple[Point, list[NodeInfo]]:
    """WAP and nodes from a layout JSON (the `wap` and `nodes` fields of session.json),
    or the paper's layout."""
    if path is None:
        return WAP, layout_nodes()
    try:
        raw = json.loads(Path(path).read_text())
        return Point(**raw["wap"]), [NodeInfo(**n) for n in raw["nodes"]]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise RecordError(f"layout {path}: unusable ({exc})") from exc


def load_calibration(path: Path) -> Calibration:
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RecordError(f"calibration {path}: unreadable ({exc})") from exc
    return Calibration.from_dict(raw.get("calibration", raw))


class CameraTrackWriter:
    """camera.csv, one flushed row per frame (same format as host.core.session.write_camera)."""

    def __init__(self, path: Path) -> None:
        self._f = open(path, "w", newline="")
        self._f.write("t_s,x_m,y_m,quality\n")
        self._f.flush()

    def write(self, t_s: float, x_m: float, y_m: float, quality: float) -> None:
        def fmt(v: float) -> str:
            return "" if math.isnan(v) else f"{v:.4f}"
        self._f.write(f"{fmt(t_s)},{fmt(x_m)},{fmt(y_m)},{fmt(quality)}\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()


class CameraRecorder(threading.Thread):
    """Tracks frames from a camera source into camera.csv until told to stop."""

    def __init__(self, source: FrameSource, tracker: PatchTracker, path: Path,
                 stop: threading.Event) -> None:
        super().__init__(name="camera", daemon=True)
        self.source, self.tracker, self.stop = source, tracker, stop
        self.writer = CameraTrackWriter(path)
        self.error: str | None = None

    def run(self) -> None:
        try:
            for t_s, frame in self.source.frames():
                if self.stop.is_set():
                    break
                sample, _ = self.tracker.track(t_s, frame)
                self.writer.write(sample.t_s, sample.x_m, sample.y_m, sample.quality)
        except Exception as exc:  # noqa: BLE001 - report, keep the serial recording going
            self.error = f"camera stopped: {exc}"
        finally:
            self.writer.close()
            self.source.close()


@dataclass
class LiveStatus:
    """Rates over the last status interval, for the status line."""

    last_t: float = field(default_factory=time.monotonic)
    readings: dict[int, int] = field(default_factory=dict)
    camera_frames: int = 0
    camera_detections: int = 0

    def line(self, elapsed_s: float, pump: Pump, camera: CameraRecorder | None,
             bytes_on_disk: int) -> str:
        now = time.monotonic()
        dt = max(1e-6, now - self.last_t)
        st = pump.decoder.stats
        rates = " ".join(f"{n}:{(c - self.readings.get(n, 0)) / dt:.1f}"
                         for n, c in sorted(st.readings_per_node.items()))
        self.readings = dict(st.readings_per_node)
        drops = sum(st.seq_gaps.values())
        text = (f"{elapsed_s:7.1f} s | readings/s {rates or '-'} | lost {drops} "
                f"crc {st.crc_failures}")
        coordinator = pump.last_status
        if coordinator is not None:  # what the coordinator itself had to drop
            dropped = sum(n.dropped for n in coordinator.nodes)
            text += (f" | coordinator dropped {dropped} overflows "
                     f"{coordinator.ring_overflows + coordinator.serial_overflows}")
        if camera is not None:
            ts = camera.tracker.stats
            frames = ts.frames - self.camera_frames
            dets = ts.detections - self.camera_detections
            self.camera_frames, self.camera_detections = ts.frames, ts.detections
            rate = 100.0 * dets / frames if frames else 0.0
            text += f" | camera {frames / dt:.1f} fps {rate:.0f}% detected"
        self.last_t = now
        return text + f" | {bytes_on_disk / 1e6:.2f} MB"


def _prepare_out(out: Path) -> None:
    if (out / RAW_FILE).exists() or (out / META_FILE).exists():
        raise RecordError(f"{out} already holds a session; record into a new directory")
    if out.exists() and not out.is_dir():
        raise RecordError(f"{out} exists and is not a directory")


def _open_camera(opts: RecordOptions, clock: Clock, wap: Point
                 ) -> tuple[FrameSource, PatchTracker, Calibration] | None:
    if opts.camera is None:
        return None
    if opts.calibration is None:
        raise RecordError("--camera needs --calibration FILE (make one with "
                          "`python -m host.collect calibrate`)")
    calibration = load_calibration(opts.calibration)
    source = FrameSource(opts.camera, clock=clock, size=calibration.image_size)
    size = source.frame_size()
    if calibration.image_size is not None and size != tuple(calibration.image_size):
        source.close()
        raise CameraError(f"camera {opts.camera} delivers {size[0]}x{size[1]} frames but "
                          f"{opts.calibration} was made on {calibration.image_size[0]}x"
                          f"{calibration.image_size[1]}: calibrate again")
    return source, PatchTracker(calibration, wap=wap), calibration


def _install_stop_handlers(stop: threading.Event, reason: list[str]) -> None:
    def handler(signum: int, _frame: object) -> None:
        reason.append(signal.Signals(signum).name)
        stop.set()
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


@dataclass
class _Inputs:
    """Everything opened and checked before a byte is written to disk."""

    source: SerialSource | ReplaySource
    hello: Hello | None
    camera: tuple[FrameSource, PatchTracker, Calibration] | None
    wap: Point
    nodes: list[NodeInfo]


def _open_inputs(opts: RecordOptions, clock: Clock) -> _Inputs:
    """Layout, camera and port, each refused with a one-line error if unusable."""
    wap, nodes = load_layout(opts.layout)
    try:
        camera = _open_camera(opts, clock, wap)
    except CameraError as exc:
        raise RecordError(str(exc)) from exc
    source = open_source(opts.port, baud=opts.baud, clock=clock, speed=opts.speed)
    source.open()
    try:
        hello = source.probe()
    except BaseException:
        source.close()
        if camera is not None:
            camera[0].close()
        raise
    return _Inputs(source, hello, camera, wap, nodes)


def _session_meta(opts: RecordOptions, inputs: _Inputs, started_utc: str) -> SessionMeta:
    camera = inputs.camera
    return SessionMeta(
        name=opts.name or Path(opts.out).name, source="collect", tick_s=DEFAULT_TICK_S,
        wap=inputs.wap, nodes=inputs.nodes, started_utc=started_utc, host=socket.gethostname(),
        firmware=hello_fields(inputs.hello) if inputs.hello else {},
        camera={"source": opts.camera, "calibration": camera[2].to_dict(),
                "fps": camera[0].fps} if camera else {},
        extra={"port": inputs.source.description, "baud": opts.baud})


def record(opts: RecordOptions, log: TextIO = sys.stderr) -> RecordSummary:
    """Record until the duration elapses, the source ends, or SIGINT/SIGTERM."""
    out = Path(opts.out)
    _prepare_out(out)
    clock = monotonic_clock(time.monotonic())
    started_utc = datetime.now(timezone.utc).isoformat(timespec="seconds")
    inputs = _open_inputs(opts, clock)
    hello = inputs.hello
    print(f"recording from {inputs.source.description}"
          + (f": coordinator fw {hello.fw_version}, MAC {hello.mac}, channel {hello.channel}"
             if hello else " (no HELLO yet)"), file=log)
    meta = _session_meta(opts, inputs, started_utc)
    write_meta(out, meta)
    stop = threading.Event()
    stop_reason: list[str] = []
    _install_stop_handlers(stop, stop_reason)
    raw = RawLogWriter(out / RAW_FILE)
    raw.write_event(clock(), "recording_started", port=inputs.source.description)
    camera = None
    if inputs.camera is not None:
        camera = CameraRecorder(inputs.camera[0], inputs.camera[1], out / CAMERA_FILE, stop)
        camera.start()
    pump = Pump(inputs.source, raw, meta, out, stop, log)
    pump.start()
    try:
        ended = _supervise(pump, stop, opts, clock, camera, out, log)
        stop_reason.extend([ended] if ended else [])
    finally:
        stop.set()
        pump.join(timeout=5.0)
        raw.write_event(clock(), "recording_stopped",
                        reason=stop_reason[0] if stop_reason else "error")
        raw.close()
        inputs.source.close()
        if camera is not None:
            camera.join(timeout=5.0)
    if pump.error is not None:
        print(f"serial reader stopped: {pump.error}", file=log)
    return _finish(out, meta, pump.decoder, camera, pump.port_losses, clock(),
                   stop_reason[0], log)


class Pump(threading.Thread):
    """Copies items from the source to raw.bin (and the live decoder) until stopped."""

    def __init__(self, source: SerialSource | ReplaySource, raw: RawLogWriter,
                 meta: SessionMeta, out: Path, stop: threading.Event, log: TextIO) -> None:
        super().__init__(name="serial", daemon=True)
        self.source, self.raw, self.meta, self.out, self.stop, self.log = (
            source, raw, meta, out, stop, log)
        self.decoder = StreamDecoder()
        self.port_losses = 0
        self.last_status: Status | None = None  # the coordinator's own counters
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            for item in self.source.items(self.stop):
                self._handle(item)
        except BaseException as exc:  # noqa: BLE001 - the main thread reports it
            self.error = exc

    def _handle(self, item: Item) -> None:
        if isinstance(item, LinkEvent):
            self.raw.write_event(item.t_s, item.name, **item.fields)
            self.port_losses += item.name == "port_lost"
            # On a terminal, start below the status line that \r keeps rewriting.
            lead = "\n" if self.log.isatty() else ""
            print(lead + f"{item.name}: " + ", ".join(f"{k}={v}" for k, v in item.fields.items()),
                  file=self.log, flush=True)
        else:
            self.raw.write_serial(item.t_s, item.data)
        for _, msg in self.decoder.feed(item):
            if isinstance(msg, Status):
                self.last_status = msg
            if isinstance(msg, Hello) and not self.meta.firmware:
                self.meta.firmware = hello_fields(msg)
                write_meta(self.out, self.meta)


def _supervise(pump: Pump, stop: threading.Event, opts: RecordOptions, clock: Clock,
               camera: CameraRecorder | None, out: Path, log: TextIO) -> str | None:
    """Status line and duration on the main thread (where signals arrive);
    returns why recording ended when it was not a signal."""
    status = LiveStatus()
    tty = log.isatty()
    interval = opts.status_interval_s or (STATUS_INTERVAL_S if tty
                                          else STATUS_INTERVAL_NOT_TTY_S)
    next_status = clock() + interval
    while not stop.wait(0.1):
        pump.raw.sync_if_due()
        now = clock()
        if not pump.is_alive():
            return "source ended"
        if opts.duration_s is not None and now >= opts.duration_s:
            return "duration reached"
        if not opts.quiet and now >= next_status:
            try:
                line = status.line(now, pump, camera,
                                   pump.raw.bytes_written + _size(out / CAMERA_FILE))
            except RuntimeError:  # the pump changed a counter dict mid-copy: next time
                continue
            print(("\r" + line) if tty else line, end="" if tty else "\n", file=log,
                  flush=True)
            next_status = now + interval
    return None


def _size(path: Path) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


def _finish(out: Path, meta: SessionMeta, decoder: StreamDecoder,
            camera: CameraRecorder | None, port_losses: int, elapsed_s: float,
            stopped_by: str, log: TextIO) -> RecordSummary:
    if log.isatty():
        print(file=log)
    if camera is not None and camera.error:
        print(camera.error, file=log)
    meta.extra["duration_s"] = round(elapsed_s, 3)
    meta.extra["stopped_by"] = stopped_by
    write_meta(out, meta)
    ticks: int | None = None
    try:
        ticks = rebuild_session(out).ticks
    except SessionError as exc:
        print(f"ticks.csv not derived: {exc}", file=log)
    st = decoder.stats
    ts = camera.tracker.stats if camera else None
    return RecordSummary(
        out=out, duration_s=elapsed_s, serial_bytes=st.bytes_fed, frames_ok=st.frames_ok,
        readings_per_node=dict(st.readings_per_node), seq_gaps=dict(st.seq_gaps),
        crc_failures=st.crc_failures, port_losses=port_losses,
        camera_frames=ts.frames if ts else 0, camera_detections=ts.detections if ts else 0,
        ticks=ticks, stopped_by=stopped_by)

