"""The raw serial log of a session (raw.bin): an append-only file of timestamped records.

Format (docs/recording.md): the 8-byte magic ``RSSIRAW1``, then records
``<u32 payload length><f64 host receive time, s><u8 kind><payload>``, little-endian.
Kind 0 holds serial bytes exactly as read from the port, kind 1 a UTF-8 JSON
event (port lost, port reopened, recording started/stopped).

The writer issues one write() per record, so a crash of the recorder (even
kill -9) leaves every record it had handed to the OS intact; it fsyncs at least
once a second so that a power cut costs at most the last second. The reader
stops at the first incomplete record and says how many bytes it ignored.
"""

from __future__ import annotations

import json
import os
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from host.core.errors import WifiDistanceError

MAGIC = b"RSSIRAW1"
KIND_SERIAL = 0
KIND_EVENT = 1
_HEADER = struct.Struct("<IdB")
# A record longer than this is not something we wrote: treat it as damage.
MAX_PAYLOAD = 16 * 1024 * 1024
DEFAULT_FSYNC_INTERVAL_S = 1.0


class RawLogError(WifiDistanceError, ValueError):
    """A file that is not a raw log (wrong magic, unreadable)."""


@dataclass(frozen=True)
class RawRecord:
    t_s: float  # host receive time, seconds since the session started
    kind: int  # KIND_SERIAL or KIND_EVENT
    payload: bytes

    @property
    def event(self) -> dict[str, Any]:
        """The JSON object of an event record."""
        if self.kind != KIND_EVENT:
            raise RawLogError("not an event record")
        return json.loads(self.payload.decode("utf-8"))


@dataclass
class RawLogContents:
    records: list[RawRecord]
    ignored_trailing_bytes: int  # an incomplete last record (what kill -9 leaves)
    file_bytes: int

    @property
    def serial_bytes(self) -> int:
        return sum(len(r.payload) for r in self.records if r.kind == KIND_SERIAL)

    def events(self) -> list[tuple[float, dict[str, Any]]]:
        return [(r.t_s, r.event) for r in self.records if r.kind == KIND_EVENT]


class RawLogWriter:
    """Appends records to raw.bin; one write() per record, fsync at most a second apart."""

    def __init__(self, path: Path | str, fsync_interval_s: float = DEFAULT_FSYNC_INTERVAL_S
                 ) -> None:
        self.path = Path(path)
        fresh = not self.path.exists() or self.path.stat().st_size == 0
        if not fresh:
            _check_magic(self.path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        if fresh:
            os.write(self._fd, MAGIC)
        self._fsync_interval_s = fsync_interval_s
        self._last_fsync = time.monotonic()
        self._dirty = False  # written since the last fsync
        self.bytes_written = os.fstat(self._fd).st_size
        self.records_written = 0

    def write_serial(self, t_s: float, data: bytes) -> None:
        self._write(t_s, KIND_SERIAL, data)

    def write_event(self, t_s: float, event: str, **fields: Any) -> None:
        body = json.dumps({"event": event, **fields}, sort_keys=True).encode("utf-8")
        self._write(t_s, KIND_EVENT, body)

    def _write(self, t_s: float, kind: int, payload: bytes) -> None:
        record = _HEADER.pack(len(payload), t_s, kind) + payload
        # os.write on a regular file writes everything or raises; loop anyway for safety.
        view = memoryview(record)
        while view:
            view = view[os.write(self._fd, view):]
        self.bytes_written += len(record)
        self.records_written += 1
        self._dirty = True
        self.sync_if_due()

    def sync_if_due(self) -> None:
        """fsync unsynced records once the last fsync is older than the interval. Call it
        when idle too (the recorder does, every 0.1 s), so a record written just before
        the port went quiet still reaches the disk within the interval."""
        now = time.monotonic()
        if self._dirty and now - self._last_fsync >= self._fsync_interval_s and self._fd >= 0:
            self._dirty = False
            os.fsync(self._fd)
            self._last_fsync = now

    def close(self) -> None:
        if self._fd >= 0:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> RawLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_magic(path: Path) -> None:
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        raise RawLogError(f"{path}: not a raw log (starts {head!r}, expected {MAGIC!r})")


def iter_records(f: BinaryIO) -> Iterator[RawRecord | int]:
    """Records from an open file positioned after the magic; finally the count of
    ignored trailing bytes (an int) if the file ends inside a record."""
    while True:
        head = f.read(_HEADER.size)
        if not head:
            return
        if len(head) < _HEADER.size:
            yield len(head)
            return
        length, t_s, kind = _HEADER.unpack(head)
        if length > MAX_PAYLOAD:
            yield len(head) + len(f.read())
            return
        payload = f.read(length)
        if len(payload) < length:
            yield len(head) + len(payload)
            return
        yield RawRecord(t_s, kind, payload)


def read_raw_log(path: Path | str) -> RawLogContents:
    """Every complete record of a raw log; an incomplete tail is counted, not raised."""
    path = Path(path)
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise RawLogError(f"{path}: cannot open ({exc.strerror})") from exc
    with f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise RawLogError(f"{path}: not a raw log (starts {head!r}, expected {MAGIC!r})")
        records: list[RawRecord] = []
        ignored = 0
        for item in iter_records(f):
            if isinstance(item, int):
                ignored = item
            else:
                records.append(item)
        size = f.tell()
    return RawLogContents(records=records, ignored_trailing_bytes=ignored, file_bytes=size)


def serial_bytes(contents: RawLogContents) -> bytes:
    """All serial payloads concatenated, as the port delivered them."""
    return b"".join(r.payload for r in contents.records if r.kind == KIND_SERIAL)
