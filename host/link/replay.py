"""A raw.bin recording played back with its timing, through the same items as a port."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from host.core.limits import GAP_S
from host.link.detect import PROBE_TIMEOUT_S
from host.link.protocol import FrameDecoder, Hello
from host.link.rawlog import KIND_EVENT, KIND_SERIAL, MAGIC, RawLogError, read_raw_log
from host.link.source import Chunk, Item, LinkError, LinkEvent


class ReplaySource:
    """A raw.bin recording played back with its timing.

    `speed` 1.0 plays in real time, 4.0 four times faster, `math.inf` (or 0 /
    None) as fast as possible. Items carry the recorded times, unscaled, so a
    replay decodes exactly as the recording did."""

    def __init__(self, path: Path | str, speed: float | None = 1.0) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            self.path = self.path / "raw.bin"
        self.speed = math.inf if not speed else float(speed)
        self.description = f"replay of {self.path} ({self._speed_text()})"
        self.ignored_trailing_bytes = 0
        self.damage: list[str] = []  # what the reader skipped or repaired, with offsets
        self._records: list = []
        self._now_s = 0.0  # recorded time of the record last handed out

    def clock(self) -> float:
        """The recording's time: that of the record last handed out."""
        return self._now_s

    def _speed_text(self) -> str:
        return "as fast as possible" if math.isinf(self.speed) else f"{self.speed:g}x real time"

    def open(self) -> None:
        if not self.path.exists() and (self.path.parent / "session.json").is_file():
            folder = self.path.parent
            raise LinkError(
                f"{folder}: a session without raw.bin (a tick table only, as `host.sim "
                "session` writes it), so there is no serial stream to replay; "
                "`python -m host.sim session --sil --out DIR` writes a session with one")
        try:
            contents = read_raw_log(self.path)
        except RawLogError as exc:
            raise LinkError(str(exc)) from exc
        self._records = contents.records
        self._now_s = self._records[0].t_s if self._records else 0.0
        self.ignored_trailing_bytes = contents.ignored_trailing_bytes
        self.damage = [f"{self.path}: {line}" for line in contents.damage_lines()]

    def items(self, stop: threading.Event | None = None) -> Iterator[Item]:
        stop = stop or threading.Event()
        if not self._records:
            return
        first_t = previous = self._records[0].t_s
        wall_start = time.monotonic()
        for rec in self._records:
            if rec.t_s - previous > GAP_S:  # a stopped recorder: no waiting through it
                first_t += rec.t_s - previous
            previous = rec.t_s
            if not math.isinf(self.speed):
                due = wall_start + (rec.t_s - first_t) / self.speed
                if stop.wait(max(0.0, due - time.monotonic())):
                    return
            elif stop.is_set():
                return
            self._now_s = rec.t_s
            if rec.kind == KIND_SERIAL:
                yield Chunk(rec.t_s, rec.payload)
            elif rec.kind == KIND_EVENT:
                ev = dict(rec.event)
                yield LinkEvent(rec.t_s, str(ev.pop("event", "unknown")), ev)

    def write(self, data: bytes) -> None:
        pass  # a recording cannot be asked anything

    def probe(self, timeout_s: float = PROBE_TIMEOUT_S) -> Hello | None:
        """The first HELLO in the recording (None if it has none)."""
        decoder = FrameDecoder()
        for rec in self._records:
            if rec.kind == KIND_SERIAL:
                for msg in decoder.feed(rec.payload):
                    if isinstance(msg, Hello):
                        return msg
        return None

    def reporting_nodes(self) -> dict[str, set[int]]:
        """{"target": ids, "reference": ids} of the nodes that send at least one valid
        reading in the recording (decoded as a replay decodes it, link 0 ids)."""
        from host.link.protocol import Reading

        decoder = FrameDecoder()
        seen: dict[str, set[int]] = {"target": set(), "reference": set()}
        for rec in self._records:
            if rec.kind == KIND_SERIAL:
                for msg in decoder.feed(rec.payload):
                    if isinstance(msg, Reading) and msg.valid:
                        seen.setdefault(msg.role, set()).add(msg.node_id)
        return seen

    def close(self) -> None:
        self._records = []


def is_recording(spec: str) -> bool:
    """True for a raw.bin file (by its magic) or a session directory holding one."""
    path = Path(spec)
    if path.is_dir():
        path = path / "raw.bin"
    if not path.is_file():
        return False
    try:
        with open(path, "rb") as f:
            return f.read(len(MAGIC)) == MAGIC
    except OSError:
        return False
