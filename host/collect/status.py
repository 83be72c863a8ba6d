"""The recorder's main thread: reads the other threads' snapshots, keeps session.json,
prints the live status line, and decides when recording ends.

It runs on the main thread because that is where SIGINT and SIGTERM arrive. It owns
session.json (the first HELLO's firmware fields are written into it the moment a
`FirmwareSeen` arrives) and the console; it touches no other thread's live state.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from host.collect.snapshots import (
    CameraSnapshot,
    Finished,
    FirmwareSeen,
    LinkNotice,
    LinkSnapshot,
    Update,
)
from host.core.session import (
    CAMERA_FILE,
    META_FILE,
    SessionError,
    SessionMeta,
    rewrite_meta_in_place,
    write_meta,
)
from host.link.source import Clock

META_RESERVE_BYTES = 4096  # room in session.json for the final fields on a full disk
WRITE_FAILED = "raw.bin write failed"  # stopped_by; `record` then exits 1

STATUS_INTERVAL_S = 1.0
STATUS_INTERVAL_NOT_TTY_S = 10.0  # a log file does not need a line every second
POLL_S = 0.1


def status_text(elapsed_s: float, link: LinkSnapshot, previous: LinkSnapshot, dt_s: float,
                camera: CameraSnapshot | None, previous_camera: CameraSnapshot | None,
                bytes_on_disk: int) -> str:
    """One status line: rates since the previous snapshot, totals so far."""
    dt = max(1e-6, dt_s)
    before = previous.readings
    rates = " ".join(f"{n}:{(c - before.get(n, 0)) / dt:.1f}"
                     for n, c in link.readings_per_node)
    text = (f"{elapsed_s:7.1f} s | readings/s {rates or '-'} | lost {link.lost_readings} "
            f"crc {link.crc_failures}")
    if link.coordinator_dropped is not None:  # what the coordinator itself had to drop
        text += (f" | coordinator dropped {link.coordinator_dropped} overflows "
                 f"{link.coordinator_overflows}")
    if camera is not None:
        earlier = previous_camera or CameraSnapshot()
        frames = camera.frames - earlier.frames
        dets = camera.detections - earlier.detections
        rate = 100.0 * dets / frames if frames else 0.0
        text += f" | camera {frames / dt:.1f} fps {rate:.0f}% detected"
    return text + f" | {bytes_on_disk / 1e6:.2f} MB"


@dataclass
class Supervisor:
    """What the main thread knows, all of it from snapshots."""

    out: Path
    meta: SessionMeta
    updates: queue.Queue[Update]
    clock: Clock
    log: TextIO
    duration_s: float | None = None
    quiet: bool = False
    status_interval_s: float | None = None
    has_camera: bool = False
    link: LinkSnapshot = field(default_factory=LinkSnapshot)
    camera: CameraSnapshot | None = None
    finished: dict[str, str | None] = field(default_factory=dict)  # who -> error
    reasons: dict[str, str | None] = field(default_factory=dict)  # who -> why it ended

    def __post_init__(self) -> None:
        self.tty = self.log.isatty()
        self._shown_link = self.link
        self._shown_camera: CameraSnapshot | None = None
        self._shown_at = time.monotonic()
        self._line_open = False  # a \r status line is on screen

    def print(self, text: str) -> None:
        """A full line, below the status line that \\r keeps rewriting."""
        if self._line_open:
            print(file=self.log)
            self._line_open = False
        print(text, file=self.log, flush=True)

    def write_meta(self) -> None:
        """session.json with room to spare; on a full disk, rewritten in that room (the
        final `stopped_by` must reach it), else SessionError naming the file."""
        try:
            write_meta(self.out, self.meta, reserve=META_RESERVE_BYTES)
        except OSError as exc:
            if not rewrite_meta_in_place(self.out, self.meta):
                raise SessionError(f"cannot be written ({exc.strerror or exc})",
                                   self.out / META_FILE) from None

    def handle(self, update: Update) -> None:
        if isinstance(update, LinkSnapshot):
            self.link = update
        elif isinstance(update, CameraSnapshot):
            self.camera = update
        elif isinstance(update, FirmwareSeen):
            if not self.meta.firmware:
                self.meta.firmware = update.fields
                self.write_meta()
        elif isinstance(update, LinkNotice):
            self.print(update.text)
        elif isinstance(update, Finished):
            self.finished[update.who] = update.error
            self.reasons[update.who] = update.reason

    def drain(self, timeout_s: float) -> None:
        """Handle what has arrived, waiting up to `timeout_s` for the first update."""
        try:
            self.handle(self.updates.get(timeout=timeout_s))
            while True:
                self.handle(self.updates.get_nowait())
        except queue.Empty:
            pass

    def wait_for(self, who: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while who not in self.finished and time.monotonic() < deadline:
            self.drain(POLL_S)

    def run(self, stop: threading.Event) -> str | None:
        """Until `stop` is set (a signal: returns None), the reader ends ("source ended"),
        raw.bin cannot be written ("raw.bin write failed") or the duration is reached
        ("duration reached")."""
        interval = self.status_interval_s or (STATUS_INTERVAL_S if self.tty
                                              else STATUS_INTERVAL_NOT_TTY_S)
        next_status = self.clock() + interval
        while not stop.is_set():
            self.drain(POLL_S)
            now = self.clock()
            if "serial" in self.finished:  # raw.bin cannot be written: nothing to record to
                return WRITE_FAILED
            if "reader" in self.finished:
                return self.reasons.get("reader") or "source ended"
            if self.duration_s is not None and now >= self.duration_s:
                return "duration reached"
            if not self.quiet and now >= next_status:
                self._status_line(now)
                next_status = now + interval
        return None

    def _status_line(self, now: float) -> None:
        shown_at = time.monotonic()
        camera = self.camera if self.has_camera else None
        line = status_text(now, self.link, self._shown_link, shown_at - self._shown_at,
                           camera, self._shown_camera,
                           self.link.raw_bytes + _size(self.out / CAMERA_FILE))
        self._shown_link, self._shown_camera, self._shown_at = self.link, camera, shown_at
        if self.tty:
            print("\r" + line, end="", file=self.log, flush=True)
            self._line_open = True
        else:
            print(line, file=self.log, flush=True)

    def close_line(self) -> None:
        if self._line_open:
            print(file=self.log)
            self._line_open = False


def _size(path: Path) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0
