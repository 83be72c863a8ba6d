"""Where the coordinator's bytes come from: a serial port (by path or pyserial URL),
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

import glob
import math
import queue
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import serial
import serial.tools.list_ports

from host.collect.rawlog import KIND_EVENT, KIND_SERIAL, MAGIC, RawLogError, read_raw_log
from host.protocol import (
    DecoderStats,
    FrameDecoder,
    Hello,
    HelloRequest,
    Message,
    encode_frame,
)

DEFAULT_BAUD = 115200  # the coordinator's default (docs/protocol.md)
# USB-serial bridges used on ESP8266 boards: Silicon Labs CP210x and WCH CH340.
COORDINATOR_USB_IDS = {(0x10C4, 0xEA60): "CP210x", (0x1A86, 0x7523): "CH340"}
READ_TIMEOUT_S = 0.05  # how long one read waits, so a stop request is seen quickly
REOPEN_INTERVAL_S = 0.1  # an unplugged port is retried this often (reopen within 2 s)
PROBE_TIMEOUT_S = 2.0  # a coordinator sends READINGs at ~100 Hz and answers HELLO at once
# A coordinator that is booting (opening the port resets an ESP8266 through DTR)
# misses a request sent at once; ask again this often while probing.
REQUEST_REPEAT_S = 0.4
# Once a valid frame proved a coordinator, wait this much longer for its HELLO.
HELLO_GRACE_S = 1.0


Clock = Callable[[], float]


class LinkError(OSError):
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
    description: str

    def open(self) -> None: ...

    def items(self, stop: threading.Event | None = None) -> Iterator[Item]: ...

    def write(self, data: bytes) -> None: ...

    def close(self) -> None: ...


def monotonic_clock(origin: float | None = None) -> Clock:
    """Seconds since `origin` (default: now) on the monotonic clock."""
    start = time.monotonic() if origin is None else origin
    return lambda: time.monotonic() - start


# --- decoding items ---------------------------------------------------------------------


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


# --- serial ports -----------------------------------------------------------------------


def _is_url(port: str) -> bool:
    return "://" in port


def _resolve(port: str) -> str:
    """A glob (`/dev/ttyUSB*`) picks its first match; anything else is used as given."""
    if _is_url(port) or not any(c in port for c in "*?["):
        return port
    matches = sorted(glob.glob(port))
    if not matches:
        raise LinkError(f"no serial port matches {port!r}")
    return matches[0]


def _open_serial(port: str, baud: int) -> serial.SerialBase:
    try:
        if _is_url(port):
            ser = serial.serial_for_url(port, baudrate=baud, timeout=READ_TIMEOUT_S)
        else:
            ser = serial.Serial(port, baudrate=baud, timeout=READ_TIMEOUT_S)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise LinkError(f"cannot open serial port {port}: {_short(exc)}") from exc
    return ser


def _short(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


class SerialSource:
    """A coordinator on a serial port. `port` is a path, a glob, a pyserial URL, or
    None to find the coordinator among USB serial adapters (again after an unplug)."""

    def __init__(self, port: str | None, baud: int = DEFAULT_BAUD,
                 clock: Clock | None = None, reconnect: bool = True) -> None:
        self.port = port
        self.baud = baud
        self.clock = clock or monotonic_clock()
        self.reconnect = reconnect
        self.device: str | None = None  # what is open now
        self.description = port or "auto-detect"
        self._ser: serial.SerialBase | None = None
        self._pending: list[Item] = []  # read while probing, handed out first
        self.hello: Hello | None = None  # the first HELLO seen: which coordinator this is

    def open(self) -> None:
        if self.port is None:
            found = find_coordinator(self.baud, clock=self.clock)
            self._ser, self.device = found.connection, found.device
            self._pending.extend(found.items)
            self.hello = self.hello or found.hello
            self.description = f"{found.device} ({found.adapter}, auto-detected)"
        else:
            self.device = _resolve(self.port)
            self._ser = _open_serial(self.device, self.baud)
            self.description = self.device

    def write(self, data: bytes) -> None:
        if self._ser is not None:
            try:
                self._ser.write(data)
            except (serial.SerialException, OSError):
                pass  # a lost port shows up in the next read; nothing to do here

    def request_hello(self) -> None:
        self.write(encode_frame(HelloRequest()))

    def probe(self, timeout_s: float = PROBE_TIMEOUT_S) -> Hello | None:
        """Ask for HELLO and read until it (or any valid frame) arrives.

        Returns the HELLO if one came; None if only other valid frames did.
        Raises LinkError when nothing valid arrived: not a coordinator. What was
        read is kept and handed out first by items(), so nothing is lost."""
        items, hello, frames = _read_for_frames(self._read_once, self.request_hello, timeout_s)
        self._pending.extend(items)
        if hello is not None and self.hello is None:
            self.hello = hello
        if frames == 0:
            raise LinkError(f"{self.description}: no coordinator frame within {timeout_s:g} s "
                            f"({sum(len(i.data) for i in items if isinstance(i, Chunk))} bytes "
                            "read, none a valid frame): not a coordinator, or wrong --baud")
        return hello

    def _read_once(self) -> Chunk | None:
        assert self._ser is not None
        data = self._ser.read(1)
        if not data:
            return None
        waiting = self._ser.in_waiting
        if waiting:
            data += self._ser.read(waiting)
        return Chunk(self.clock(), bytes(data))

    def items(self, stop: threading.Event | None = None) -> Iterator[Item]:
        stop = stop or threading.Event()
        while not stop.is_set():
            while self._pending:  # what a probe read: before anything newer
                yield self._pending.pop(0)
            try:
                chunk = self._read_once()
            except (serial.SerialException, OSError) as exc:
                lost_at = self.clock()
                yield LinkEvent(lost_at, "port_lost", {"port": self.device, "error": _short(exc)})
                self._close_port()
                if not self.reconnect or not self._reopen(stop):
                    return
                yield LinkEvent(self.clock(), "port_reopened",
                                {"port": self.device, "gap_s": round(self.clock() - lost_at, 3)})
                yield from self._confirm_reopened()
                continue
            if chunk is not None:
                yield chunk
        while self._pending:  # stopped while a probe held bytes: they were received
            yield self._pending.pop(0)

    def _confirm_reopened(self) -> Iterator[Item]:
        """Ask the reopened port for HELLO. A device path can come back as another
        device (a pty number reused, a different board plugged in): say so in the
        stream rather than silently recording it as the same coordinator."""
        try:
            hello = self.probe()
        except (serial.SerialException, OSError) as exc:
            if not isinstance(exc, LinkError):
                return  # lost again while probing: the next read reports it
            yield LinkEvent(self.clock(), "port_not_coordinator",
                            {"port": self.device, "error": str(exc)})
            return
        if hello is not None:
            if self.hello is not None and hello.mac != self.hello.mac:
                yield LinkEvent(self.clock(), "coordinator_changed",
                                {"port": self.device, "mac": hello.mac,
                                 "previous_mac": self.hello.mac})
            self.hello = hello

    def _reopen(self, stop: threading.Event) -> bool:
        while not stop.wait(REOPEN_INTERVAL_S):
            try:
                self.open()
                return True
            except LinkError:
                continue
        return False

    def _close_port(self) -> None:
        if self._ser is not None:
            try:
                self._ser.close()
            except (serial.SerialException, OSError):
                pass
            self._ser = None

    def close(self) -> None:
        self._close_port()


class MergedSource:
    """Several coordinators read at once, one thread each, their items in one stream.

    Every item is tagged with its link, the position of its port in the list: node ids
    are only unique per coordinator, so the link is what tells two targets apart. All
    sources share one clock, so their receive times compare."""

    def __init__(self, sources: list[SerialSource]) -> None:
        if len(sources) < 2:
            raise ValueError("MergedSource needs at least two sources")
        self.sources = sources
        self.clock = sources[0].clock

    @property
    def description(self) -> str:
        return " + ".join(f"[link {k}] {s.description}" for k, s in enumerate(self.sources))

    def open(self) -> None:
        opened: list[SerialSource] = []
        try:
            for source in self.sources:
                source.open()
                opened.append(source)
        except BaseException:
            for source in opened:  # all or nothing: no port left open behind an error
                source.close()
            raise

    def items(self, stop: threading.Event | None = None) -> Iterator[Item]:
        stop = stop or threading.Event()
        inbox: queue.Queue[Any] = queue.Queue()
        for link, source in enumerate(self.sources):
            threading.Thread(target=self._pump, args=(link, source, stop, inbox),
                             daemon=True).start()
        running = len(self.sources)
        while running:
            item = inbox.get()
            if item is None:  # one source has ended
                running -= 1
            elif isinstance(item, BaseException):
                stop.set()
                raise item
            else:
                yield item

    @staticmethod
    def _pump(link: int, source: SerialSource, stop: threading.Event,
              inbox: queue.Queue[Any]) -> None:
        try:
            for item in source.items(stop):
                inbox.put(replace(item, link=link))
        except Exception as exc:  # raised where the merged stream is read
            inbox.put(exc)
        finally:
            inbox.put(None)

    def write(self, data: bytes) -> None:
        for source in self.sources:
            source.write(data)

    def close(self) -> None:
        for source in self.sources:
            source.close()


def _read_for_frames(read_once: Callable[[], Chunk | None], request: Callable[[], None],
                     timeout_s: float) -> tuple[list[Chunk], Hello | None, int]:
    """Ask for HELLO and read until it arrives (or the timeout, counting valid frames)."""
    # Treat the first byte as a frame start: a port opened mid-frame costs this
    # throwaway decoder one CRC failure, a port opened at a frame start keeps it.
    decoder = FrameDecoder(start_synced=True)
    items: list[Chunk] = []
    hello: Hello | None = None
    now = time.monotonic()
    deadline, next_request = now + timeout_s, now
    while now < deadline and hello is None:
        if now >= next_request:
            request()
            next_request = now + REQUEST_REPEAT_S
        chunk = read_once()
        now = time.monotonic()
        if chunk is None:
            continue
        items.append(chunk)
        for msg in decoder.feed(chunk.data):
            if isinstance(msg, Hello):
                hello = msg
        if decoder.stats.frames_ok and hello is None:
            deadline = min(deadline, now + HELLO_GRACE_S)
    return items, hello, decoder.stats.frames_ok


@dataclass
class DetectedPort:
    device: str
    adapter: str  # "CP210x" / "CH340"
    connection: serial.SerialBase
    hello: Hello | None
    items: list[Item]


def candidate_ports() -> list[tuple[str, str]]:
    """(device, adapter name) of every attached USB serial adapter a coordinator uses."""
    found = []
    for info in serial.tools.list_ports.comports():
        adapter = COORDINATOR_USB_IDS.get((info.vid, info.pid))
        if adapter is not None:
            found.append((info.device, adapter))
    return sorted(found)


def find_coordinator(baud: int = DEFAULT_BAUD, clock: Clock | None = None,
                     timeout_s: float = PROBE_TIMEOUT_S) -> DetectedPort:
    """The first CP210x/CH340 adapter that answers like a coordinator."""
    clock = clock or monotonic_clock()
    candidates = candidate_ports()
    if not candidates:
        raise LinkError("no coordinator found: no CP210x (10C4:EA60) or CH340 (1A86:7523) "
                        "USB serial adapter is attached; pass --port")
    tried = []
    for device, adapter in candidates:
        try:
            ser = _open_serial(device, baud)
        except LinkError as exc:
            tried.append(f"{device}: {exc}")
            continue
        def read_once(ser: serial.SerialBase = ser) -> Chunk | None:
            data = ser.read(1)
            if data and ser.in_waiting:
                data += ser.read(ser.in_waiting)
            return Chunk(clock(), bytes(data)) if data else None

        try:
            items, hello, frames = _read_for_frames(
                read_once, lambda ser=ser: ser.write(encode_frame(HelloRequest())), timeout_s)
        except (serial.SerialException, OSError) as exc:
            items, hello, frames = [], None, 0
            tried.append(f"{device}: {_short(exc)}")
        if frames:
            return DetectedPort(device, adapter, ser, hello, list(items))
        ser.close()
        tried.append(f"{device}: no coordinator frames")
    raise LinkError("no coordinator found among " + "; ".join(tried))


# --- replay -----------------------------------------------------------------------------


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
        self._records: list = []

    def _speed_text(self) -> str:
        return "as fast as possible" if math.isinf(self.speed) else f"{self.speed:g}x real time"

    def open(self) -> None:
        try:
            contents = read_raw_log(self.path)
        except RawLogError as exc:
            raise LinkError(str(exc)) from exc
        self._records = contents.records
        self.ignored_trailing_bytes = contents.ignored_trailing_bytes

    def items(self, stop: threading.Event | None = None) -> Iterator[Item]:
        stop = stop or threading.Event()
        if not self._records:
            return
        first_t = self._records[0].t_s
        wall_start = time.monotonic()
        for rec in self._records:
            if not math.isinf(self.speed):
                due = wall_start + (rec.t_s - first_t) / self.speed
                if stop.wait(max(0.0, due - time.monotonic())):
                    return
            elif stop.is_set():
                return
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


def open_source(spec: str | None, baud: int = DEFAULT_BAUD, clock: Clock | None = None,
                speed: float | None = 1.0, reconnect: bool = True) -> SerialSource | ReplaySource:
    """The source a user named: a recording, a port/URL/glob, or None for auto-detect.
    The caller still calls .open() (which raises LinkError with a one-line reason)."""
    if spec is not None and is_recording(spec):
        return ReplaySource(spec, speed=speed)
    return SerialSource(spec, baud=baud, clock=clock, reconnect=reconnect)
