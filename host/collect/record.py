"""`python -m host.collect record`: coordinator stream + camera track -> a session.

Nothing recorded may be lost: every chunk read from the port goes to raw.bin in
its own write() the moment it arrives (fsync at least once a second), camera
rows are flushed as they are tracked, session.json is replaced atomically, and
the derived tick table is written only at the end (and can always be rebuilt
from raw.bin). Bad input (no such port, not a coordinator, an unreadable camera)
is refused before the session directory is created.

The work is split so that one thread owns each file and threads share only
frozen snapshots passed over queues:

    port reader  (serial_pump.PortReader)   source items -> item queue
    raw writer   (serial_pump.RawRecorder)  item queue -> raw.bin; LinkSnapshots
    camera pump  (camera_pump.CameraPump)   frames -> camera.csv; CameraSnapshots
    main thread  (status.Supervisor)        snapshots -> session.json, console;
                                            signals, duration, end of source
"""

from __future__ import annotations

import queue
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import TextIO

from host.collect.camera_pump import CameraPump
from host.collect.inputs import Inputs, open_inputs, prepare_out, session_meta
from host.collect.rebuild import rebuild_session
from host.collect.serial_pump import PortReader, RawRecorder, StopRecording
from host.collect.snapshots import CameraSnapshot, LinkSnapshot, Update
from host.collect.status import WRITE_FAILED, Supervisor
from host.core.session import (
    CAMERA_FILE,
    RAW_FILE,
    TICKS_FILE,
    SessionError,
    SessionMeta,
    read_meta,
)
from host.link.detect import DEFAULT_BAUD
from host.link.rawlog import RawLogWriter
from host.link.replay import ReplaySource
from host.link.source import monotonic_clock

JOIN_TIMEOUT_S = 5.0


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
    camera_markers: int = 0  # of the detections, those from the marker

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
            out.append(f"  camera: {self.camera_frames} frames, {rate:.1f}% with a detection"
                       f", {self.camera_markers} from the marker")
        out.append(f"  ticks.csv: {self.ticks} rows" if self.ticks is not None
                   else "  ticks.csv: not derived (run `python -m host.collect rebuild`)")
        return out


def _install_stop_handlers(stop: threading.Event, reason: list[str]) -> None:
    def handler(signum: int, _frame: object) -> None:
        reason.append(signal.Signals(signum).name)
        stop.set()
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def record(opts: RecordOptions, log: TextIO = sys.stderr) -> RecordSummary:
    """Record until the duration elapses, the source ends, or SIGINT/SIGTERM."""
    out = Path(opts.out)
    prepare_out(out)
    wall_clock = monotonic_clock(time.monotonic())
    started_utc = datetime.now(timezone.utc).isoformat(timespec="seconds")
    # Before the port opens: a Ctrl-C while it is probed for HELLO (up to a few seconds)
    # ends the session once the probe is done, with what it read, instead of escaping
    # as an interrupt that would lose it.
    stop = threading.Event()
    stop_reason: list[str] = []
    _install_stop_handlers(stop, stop_reason)
    inputs = open_inputs(opts.port, opts.baud, opts.speed, opts.layout, opts.camera,
                         opts.calibration, wall_clock)
    source, hello = inputs.source, inputs.hello
    # Session time is the source's clock: the wall clock for a port, the recorded times
    # for a replay (so a recording made from a replay keeps the span it was recorded in).
    # A replay's clock is one float the reader thread sets: safe to read from any thread.
    clock = source.clock
    print(f"recording from {source.description}"
          + (f": coordinator fw {hello.fw_version}, MAC {hello.mac}, channel {hello.channel}"
             if hello else " (no HELLO yet)"), file=log)
    meta = session_meta(opts.name or out.name, inputs, started_utc, opts.baud)
    _copy_replayed_camera(inputs, meta, out)
    updates: queue.Queue[Update] = queue.Queue()
    supervisor = Supervisor(out, meta, updates, clock, log, duration_s=opts.duration_s,
                            quiet=opts.quiet, status_interval_s=opts.status_interval_s,
                            has_camera=inputs.camera is not None)
    supervisor.write_meta()
    items: queue.Queue = queue.Queue()
    writer = RawRecorder(RawLogWriter(out / RAW_FILE), items, updates, clock,
                         port=source.description, known_firmware=bool(meta.firmware))
    writer.start()
    camera = None
    if inputs.camera is not None:
        camera = CameraPump(inputs.camera.source, inputs.camera.tracker, out / CAMERA_FILE,
                            updates, stop)
        camera.start()
    reader = PortReader(source, items, updates, stop, until_s=opts.duration_s)
    reader.start()
    try:
        ended = supervisor.run(stop)
        stop_reason.extend([ended] if ended else [])
    finally:
        stop.set()
        reader.join(timeout=JOIN_TIMEOUT_S)
        items.put(StopRecording(stop_reason[0] if stop_reason else "error"))
        supervisor.wait_for("serial", JOIN_TIMEOUT_S)
        writer.join(timeout=JOIN_TIMEOUT_S)
        source.close()
        if camera is not None:
            supervisor.wait_for("camera", JOIN_TIMEOUT_S)
            camera.join(timeout=JOIN_TIMEOUT_S)
        supervisor.drain(0.0)
    return _finish(supervisor, clock(), stop_reason[0])


def _copy_replayed_camera(inputs: Inputs, meta: SessionMeta, out: Path) -> None:
    """A replay of a session that has a camera track keeps it: a replay keeps the
    recorded times, so the original's camera.csv is the copy's ground truth as it is."""
    source = inputs.source
    if inputs.camera is not None or not isinstance(source, ReplaySource):
        return
    original = source.path.parent
    if not (original / CAMERA_FILE).is_file():
        return
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(original / CAMERA_FILE, out / CAMERA_FILE)
    try:
        meta.camera = dict(read_meta(original).camera)
    except SessionError:
        meta.camera = {}
    meta.camera["copied_from"] = str(original / CAMERA_FILE)


def _finish(supervisor: Supervisor, elapsed_s: float, stopped_by: str) -> RecordSummary:
    supervisor.close_line()
    if supervisor.finished.get("serial"):  # the writer failed, whatever else ended too
        stopped_by = WRITE_FAILED
    for who in ("reader", "serial", "camera"):
        if supervisor.finished.get(who):
            supervisor.print(str(supervisor.finished[who]))
    out, meta = supervisor.out, supervisor.meta
    meta.extra["duration_s"] = round(elapsed_s, 3)
    meta.extra["stopped_by"] = stopped_by
    supervisor.write_meta()
    ticks: int | None = None
    try:
        ticks = rebuild_session(out).ticks
    except SessionError as exc:
        supervisor.print(f"ticks.csv not derived: {exc}")
    except OSError as exc:  # a full disk: raw.bin is whole; rebuild once there is room
        supervisor.print(f"ticks.csv not derived: {exc.filename or out / TICKS_FILE}: "
                         f"{exc.strerror or exc}; run `python -m host.collect rebuild {out}` "
                         "once there is room")
    link: LinkSnapshot = supervisor.link
    cam: CameraSnapshot = supervisor.camera or CameraSnapshot()
    return RecordSummary(
        out=out, duration_s=elapsed_s, serial_bytes=link.serial_bytes,
        frames_ok=link.frames_ok, readings_per_node=link.readings,
        seq_gaps=dict(link.seq_gaps), crc_failures=link.crc_failures,
        port_losses=link.port_losses, camera_frames=cam.frames,
        camera_detections=cam.detections, camera_markers=cam.markers, ticks=ticks,
        stopped_by=stopped_by)
