"""What every source of coordinator bytes yields, and the decoder over it.

Where the coordinator's bytes come from: a serial port (by path or pyserial URL),
an auto-detected USB adapter, or a raw.bin recording played back.

Every source yields the same items, so recording, inference and replay run
through one code path::

    source = open_source("/dev/ttyUSB0")          # or "socket://h:p", "loop://",
    source.open()                                 #    "session/raw.bin", None (auto)
    decoder = StreamDecoder()
    for item in source.items(stop_event):         # Chunk or LinkEvent
        for t_s, msg in decoder.feed(item):       # (host time, protocol message)
            ...

`Chunk.t_s` is the host receive time in seconds on the clock the source was
given (the session clock while recording); a replay yields the times that
were recorded. A serial source that loses its port (USB unplug) yields a
`port_lost` event, keeps trying to reopen it every 0.1 s and yields
`port_reopened` with the length of the gap once it is back.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

from host.core.errors import WifiDistanceError
from host.link.protocol import DecoderStats, FrameDecoder, Message

Clock = Callable[[], float]


class LinkError(WifiDistanceError, OSError):
    """A source that cannot be opened or is not a coordinator (one-line message)."""


@dataclass(frozen=True)
class Chunk:
    """Bytes as one read returned them, stamped when the read returned."""

    t_s: float
    data: bytes
    link: int = 0  # which coordinator, when several are read at once (MergedSource)


@dataclass(frozen=True)
class LinkEvent:
    """Something that happened to the link: `port_lost`, `port_reopened`, ..."""

    t_s: float
    name: str
    fields: dict[str, Any] = field(default_factory=dict)
    link: int = 0


Item = Chunk | LinkEvent


class Source(Protocol):
    """A port, several ports, or a recording: opened, read as items, closed.

    `clock` is the clock the source stamps its items with (a recording's is the
    recorded time of the record last handed out)."""

    @property
    def description(self) -> str: ...

    def clock(self) -> float: ...

    def open(self) -> None: ...

    def items(self, stop: threading.Event | None = None) -> Iterator[Item]: ...

    def write(self, data: bytes) -> None: ...

    def close(self) -> None: ...


def monotonic_clock(origin: float | None = None) -> Clock:
    """Seconds since `origin` (default: now) on the monotonic clock."""
    start = time.monotonic() if origin is None else origin
    return lambda: time.monotonic() - start


class StreamDecoder:
    """Messages out of a stream of items, each stamped with the receive time of the
    chunk that completed it. A lost port ends any half-received frame, so bytes from
    before and after an unplug are never glued into one frame."""

    def __init__(self) -> None:
        self.decoder = FrameDecoder(start_synced=True)
        self.events: list[LinkEvent] = []

    @property
    def stats(self) -> DecoderStats:
        return self.decoder.stats

    def feed(self, item: Item) -> list[tuple[float, Message]]:
        if isinstance(item, LinkEvent):
            self.events.append(item)
            if item.name == "port_lost":
                self.decoder.feed(b"\x00")
            return []
        return [(item.t_s, msg) for msg in self.decoder.feed(item.data)]
