"""The raw serial log of a session (raw.bin): an append-only file of timestamped records.

Format 2 (docs/recording.md), little-endian: the 8-byte magic ``RSSIRAW2``, then
records ``<4-byte mark 1E 52 52 1F><u32 payload length><f64 host receive time, s>
<u8 kind><u32 CRC-32 of the 17 bytes before it><payload><u32 CRC-32 of the payload>``.
Kind 0 holds serial bytes exactly as read from the port, kind 1 a UTF-8 JSON
event (port lost, port reopened, recording started/stopped).

The writer issues one write() per record, so a crash of the recorder (even
kill -9) leaves every record it had handed to the OS intact; it fsyncs at least
once a second so that a power cut costs at most the last second.

The reader checks every record. A damaged one (bad mark, header or payload CRC,
an event that is not a JSON object, an unknown kind) is skipped to the next
record whose mark and CRCs check out, and every skip is kept with its byte
offset (`RawLogContents.skips`). A record cut short by the end of the file (what
kill -9 or a power cut leaves) is the torn tail, counted apart
(`ignored_trailing_bytes`); a record mid-file that claims to run past the end while
whole records follow is damage, skipped like any other. Resynchronising costs a
bounded amount of CRC work (RESYNC_CRC_PER_BYTE), whatever the file holds. A record
time that is not finite, implausibly large or earlier than the record before it is
replaced by the previous record's time
and listed in `time_repairs`, so replay and rebuild never see time run backwards
or jump to 1e300. Format 1 files (``RSSIRAW1``: no mark, no CRCs) are still read;
they cannot be resynchronised, so the reader stops at the first implausible
header and reports the rest as one damaged stretch.
"""

from __future__ import annotations

import json
import math
import os
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from host.core.errors import WifiDistanceError
from host.core.limits import SESSION_MAX_S

MAGIC = b"RSSIRAW2"
MAGIC_V1 = b"RSSIRAW1"
FORMAT_VERSION = 2
RECORD_MARK = b"\x1eRR\x1f"
KIND_SERIAL = 0
KIND_EVENT = 1
KINDS = (KIND_SERIAL, KIND_EVENT)
_HEADER = struct.Struct("<IdB")  # length, time, kind (format 1's whole header)
_V2_HEAD = len(RECORD_MARK) + _HEADER.size  # 17 bytes covered by the header CRC
_V2_HEADER_SIZE = _V2_HEAD + 4
_CRC = struct.Struct("<I")
RECORD_OVERHEAD = _V2_HEADER_SIZE + _CRC.size  # 25 bytes around each payload
# A record longer than this is not something we wrote (the writer splits longer serial
# reads; a port hands over a few KiB at a time): treat it as damage.
MAX_PAYLOAD = 64 * 1024
# Record times are seconds since the session started; anything outside this is damage.
MIN_TIME_S = -1.0
MAX_TIME_S = SESSION_MAX_S
# Resynchronising checks candidate records' payload CRCs; up to a probe at byte P they
# may have cost RESYNC_CRC_FLOOR + RESYNC_CRC_PER_BYTE * P bytes of CRC in all, so a
# file of forged headers reads in time linear in its size. A candidate past that is
# skipped unchecked; whole records further on are found again as the budget refills.
RESYNC_CRC_PER_BYTE = 16
RESYNC_CRC_FLOOR = 16 * 1024 * 1024
DEFAULT_FSYNC_INTERVAL_S = 1.0


class RawLogError(WifiDistanceError, ValueError):
    """A file that is not a raw log (wrong magic, unreadable)."""


@dataclass(frozen=True)
class RawRecord:
    t_s: float  # host receive time, seconds since the session started
    kind: int  # KIND_SERIAL or KIND_EVENT
    payload: bytes
    offset: int = -1  # byte offset of the record in its file

    @property
    def event(self) -> dict[str, Any]:
        """The JSON object of an event record (the reader has checked that it is one)."""
        if self.kind != KIND_EVENT:
            raise RawLogError("not an event record")
        value = _event_object(self.payload)
        if value is None:
            raise RawLogError(f"event record at byte {self.offset} is not a JSON object")
        return value


@dataclass(frozen=True)
class Skip:
    """A stretch of the file that held no usable record."""

    offset: int  # where it starts
    length: int  # bytes skipped
    reason: str

    def __str__(self) -> str:
        return f"byte {self.offset}: {self.length} bytes skipped ({self.reason})"


@dataclass
class RawLogContents:
    records: list[RawRecord]
    ignored_trailing_bytes: int  # an incomplete last record (what kill -9 leaves)
    file_bytes: int
    skips: list[Skip] = field(default_factory=list)  # damage, with byte offsets
    time_repairs: list[str] = field(default_factory=list)  # "byte N: why", one per record
    version: int = FORMAT_VERSION
    resync_crc_bytes: int = 0  # CRC work spent on resync candidates (bounded)

    @property
    def serial_bytes(self) -> int:
        return sum(len(r.payload) for r in self.records if r.kind == KIND_SERIAL)

    @property
    def skipped_bytes(self) -> int:
        return sum(s.length for s in self.skips)

    def events(self) -> list[tuple[float, dict[str, Any]]]:
        return [(r.t_s, r.event) for r in self.records if r.kind == KIND_EVENT]

    def damage_lines(self, limit: int = 5) -> list[str]:
        """What the reader had to skip or repair, a line each (the first `limit` of each)."""
        lines = []
        if self.skips:
            lines.append(f"{len(self.skips)} damaged stretch(es), {self.skipped_bytes} bytes "
                         "skipped: " + "; ".join(str(s) for s in self.skips[:limit])
                         + ("; ..." if len(self.skips) > limit else ""))
        if self.time_repairs:
            lines.append(f"{len(self.time_repairs)} record time(s) replaced by the previous "
                         "record's: " + "; ".join(self.time_repairs[:limit])
                         + ("; ..." if len(self.time_repairs) > limit else ""))
        if self.ignored_trailing_bytes:
            lines.append(f"torn tail: the last {self.ignored_trailing_bytes} bytes are an "
                         "incomplete record (the recorder stopped mid-write), ignored")
        return lines


def _event_object(payload: bytes) -> dict[str, Any] | None:
    try:
        value = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None
    return value if isinstance(value, dict) else None


def encode_record(t_s: float, kind: int, payload: bytes) -> bytes:
    """One format-2 record."""
    head = RECORD_MARK + _HEADER.pack(len(payload), t_s, kind)
    return (head + _CRC.pack(zlib.crc32(head)) + payload + _CRC.pack(zlib.crc32(payload)))


class RawLogWriter:
    """Appends records to raw.bin; one write() per record, fsync at most a second apart."""

    def __init__(self, path: Path | str, fsync_interval_s: float = DEFAULT_FSYNC_INTERVAL_S
                 ) -> None:
        self.path = Path(path)
        fresh = not self.path.exists() or self.path.stat().st_size == 0
        # An existing file is continued in its own format (format 1 files stay format 1).
        self.version = FORMAT_VERSION if fresh else _check_magic(self.path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        if fresh:
            self._os_write(MAGIC)
        self._fsync_interval_s = fsync_interval_s
        self._last_fsync = time.monotonic()
        self._dirty = False  # written since the last fsync
        self.bytes_written = os.fstat(self._fd).st_size
        self.records_written = 0

    def write_serial(self, t_s: float, data: bytes) -> None:
        for start in range(0, max(len(data), 1), MAX_PAYLOAD):  # longer: several records
            self._write(t_s, KIND_SERIAL, data[start:start + MAX_PAYLOAD])

    def write_event(self, t_s: float, event: str, **fields: Any) -> None:
        body = json.dumps({"event": event, **fields}, sort_keys=True).encode("utf-8")
        self._write(t_s, KIND_EVENT, body)

    def _write(self, t_s: float, kind: int, payload: bytes) -> None:
        record = (encode_record(t_s, kind, payload) if self.version == FORMAT_VERSION
                  else _HEADER.pack(len(payload), t_s, kind) + payload)
        # os.write on a regular file writes everything or raises; loop anyway for safety.
        self._os_write(record)
        self.bytes_written += len(record)
        self.records_written += 1
        self._dirty = True
        self.sync_if_due()

    def _os_write(self, data: bytes) -> None:
        """All of data, or OSError naming the file (a full disk: ENOSPC)."""
        view = memoryview(data)
        try:
            while view:
                view = view[os.write(self._fd, view):]
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(self.path)) from None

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


def _check_magic(path: Path) -> int:
    """The format version of an existing raw log (RawLogError if it is none)."""
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if head == MAGIC:
        return FORMAT_VERSION
    if head == MAGIC_V1:
        return 1
    raise RawLogError(f"{path}: not a raw log (starts {head!r}, expected {MAGIC!r})")


class _Reader:
    """One pass over a raw log's bytes, collecting records, skips and repairs."""

    def __init__(self, data: bytes, version: int) -> None:
        self.data = data
        self.version = version
        self.records: list[RawRecord] = []
        self.skips: list[Skip] = []
        self.time_repairs: list[str] = []
        self.torn = 0
        self._last_t: float | None = None
        self.resync_crc_bytes = 0  # payload bytes CRC-checked for resync candidates

    # --- format 2 -----------------------------------------------------------------

    def _at(self, pos: int, candidate: bool = False) -> tuple[str, int, str]:
        """("ok" | "short" | "bad", end of the record, why not ok) for a record at pos.

        Everything cheap is checked before the payload's CRC: the mark, the header's CRC,
        the claimed length against MAX_PAYLOAD and against the file. A `candidate` (a
        resync probe) must also be followed by a record mark or the end of the file, and
        its CRC is paid from the resync budget."""
        data, n = self.data, len(self.data)
        have = data[pos:pos + _V2_HEADER_SIZE]
        if not RECORD_MARK.startswith(have[:4]):  # a whole mark, or its start at the very end
            return "bad", pos, "no record mark"
        if len(have) < _V2_HEADER_SIZE:
            return "short", n, "a header cut short by the end of the file"
        (crc,) = _CRC.unpack_from(have, _V2_HEAD)
        if zlib.crc32(have[:_V2_HEAD]) != crc:
            return "bad", pos, "header CRC mismatch"
        length, _, _ = _HEADER.unpack_from(have, 4)
        if length > MAX_PAYLOAD:
            return "bad", pos, f"length {length} too large"
        end = pos + _V2_HEADER_SIZE + length + _CRC.size
        if end > n:
            return "short", n, f"length {length} runs past the end of the file"
        if candidate:
            if not RECORD_MARK.startswith(data[end:end + len(RECORD_MARK)]):
                return "bad", pos, "not followed by a record"
            allowed = RESYNC_CRC_FLOOR + RESYNC_CRC_PER_BYTE * pos
            if self.resync_crc_bytes + length > allowed:
                return "bad", pos, "resync budget spent"
            self.resync_crc_bytes += length
        (pcrc,) = _CRC.unpack_from(data, end - _CRC.size)
        if zlib.crc32(data[pos + _V2_HEADER_SIZE:end - _CRC.size]) != pcrc:
            return "bad", pos, "payload CRC mismatch"
        return "ok", end, ""

    def _scan(self, pos: int) -> tuple[int | None, int | None]:
        """After pos: where the next whole record starts, and (when none does) where the
        first record cut short by the end of the file starts (the torn tail)."""
        first_short = None
        probe = pos + 1
        while (probe := self.data.find(RECORD_MARK, probe)) >= 0:
            state, _, _ = self._at(probe, candidate=True)
            if state == "ok":
                return probe, None
            if state == "short" and first_short is None:
                first_short = probe
            probe += 1
        return None, first_short

    def read_v2(self, pos: int) -> None:
        """Records in order. A record that is damaged, or that claims to run past the end
        of the file while whole records follow it, is skipped to the next whole record;
        only a record with none after it is the torn tail."""
        n = len(self.data)
        while pos < n:
            state, end, why = self._at(pos)
            if state == "ok":
                length, t_s, kind = _HEADER.unpack_from(self.data, pos + 4)
                self._keep(pos, end, t_s, kind,
                           self.data[pos + _V2_HEADER_SIZE:end - _CRC.size])
                pos = end
                continue
            nxt, torn = self._scan(pos)
            if nxt is None and state == "short":
                self.torn = n - pos
                return
            stop = nxt if nxt is not None else (torn if torn is not None else n)
            self.skips.append(Skip(pos, stop - pos, why))
            if nxt is None:
                self.torn = n - stop
                return
            pos = nxt

    # --- format 1 -----------------------------------------------------------------

    def read_v1(self, pos: int) -> None:
        n = len(self.data)
        while pos < n:
            if n - pos < _HEADER.size:
                self.torn = n - pos
                return
            length, t_s, kind = _HEADER.unpack_from(self.data, pos)
            end = pos + _HEADER.size + length
            if length > MAX_PAYLOAD or kind not in KINDS:
                self.skips.append(Skip(pos, n - pos, "implausible format-1 header (kind "
                                       f"{kind}, length {length}); format 1 has no record "
                                       "marks to resynchronise on"))
                return
            if end > n:
                self.torn = n - pos
                return
            self._keep(pos, end, t_s, kind, self.data[pos + _HEADER.size:end])
            pos = end

    # --- both ---------------------------------------------------------------------

    def _keep(self, pos: int, end: int, t_s: float, kind: int, payload: bytes) -> None:
        if kind not in KINDS:
            self.skips.append(Skip(pos, end - pos, f"unknown record kind {kind}"))
            return
        if kind == KIND_EVENT and _event_object(payload) is None:
            self.skips.append(Skip(pos, end - pos, "event record is not a JSON object"))
            return
        previous = self._last_t if self._last_t is not None else 0.0
        if not (math.isfinite(t_s) and MIN_TIME_S <= t_s <= MAX_TIME_S):
            self.time_repairs.append(f"byte {pos}: time {t_s!r} out of range")
            t_s = previous
        elif self._last_t is not None and t_s < self._last_t:
            self.time_repairs.append(f"byte {pos}: time {t_s:.6f} s before the previous "
                                     f"record's {self._last_t:.6f} s")
            t_s = self._last_t
        self._last_t = t_s
        self.records.append(RawRecord(t_s, kind, bytes(payload), pos))


def read_raw_log(path: Path | str) -> RawLogContents:
    """Every intact record of a raw log; damage is skipped and listed, a torn tail counted,
    never raised. RawLogError only for a file that is not a raw log at all."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RawLogError(f"{path}: cannot open ({exc.strerror})") from exc
    head = data[:len(MAGIC)]
    if head not in (MAGIC, MAGIC_V1):
        raise RawLogError(f"{path}: not a raw log (starts {head!r}, expected {MAGIC!r})")
    version = FORMAT_VERSION if head == MAGIC else 1
    reader = _Reader(data, version)
    if version == FORMAT_VERSION:
        reader.read_v2(len(MAGIC))
    else:
        reader.read_v1(len(MAGIC))
    return RawLogContents(records=reader.records, ignored_trailing_bytes=reader.torn,
                          file_bytes=len(data), skips=reader.skips,
                          time_repairs=reader.time_repairs, version=version,
                          resync_crc_bytes=reader.resync_crc_bytes)


def serial_bytes(contents: RawLogContents) -> bytes:
    """All serial payloads concatenated, as the port delivered them."""
    return b"".join(r.payload for r in contents.records if r.kind == KIND_SERIAL)
