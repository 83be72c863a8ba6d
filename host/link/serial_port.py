"""A coordinator on a serial port: by path, glob or pyserial URL, or auto-detected,
reopened after an unplug."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import serial

from host.link.detect import (
    DEFAULT_BAUD,
    HELLO_GRACE_S,
    PROBE_TIMEOUT_S,
    find_coordinator,
    probe_stream,
    read_for_frames,
)
from host.link.port_io import open_serial, read_chunk, resolve_port, short_error
from host.link.protocol import Hello, HelloRequest, encode_frame
from host.link.source import Chunk, Clock, Item, LinkError, LinkEvent, monotonic_clock

REOPEN_INTERVAL_S = 0.1  # an unplugged port is retried this often (reopen within 2 s)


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
        self._reopening = False

    def open(self) -> None:
        if self.port is None:
            # Reopening, detection stops at the first valid frame: what it read is handed
            # out then, and the HELLO check streams (_confirm_reopened) instead of holding.
            found = find_coordinator(self.baud, clock=self.clock,
                                     hello_grace_s=0.0 if self._reopening else HELLO_GRACE_S)
            self._ser, self.device = found.connection, found.device
            self._pending.extend(found.items)
            self.hello = self.hello or found.hello
            self.description = f"{found.device} ({found.adapter}, auto-detected)"
        else:
            self.device = resolve_port(self.port)
            self._ser = open_serial(self.device, self.baud)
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
        items, hello, frames = read_for_frames(self._read_once, self.request_hello, timeout_s)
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
        return read_chunk(self._ser, self.clock)

    def items(self, stop: threading.Event | None = None) -> Iterator[Item]:
        stop = stop or threading.Event()
        while not stop.is_set():
            while self._pending:  # what a probe read: before anything newer
                yield self._pending.pop(0)
            try:
                chunk = self._read_once()
            except (serial.SerialException, OSError) as exc:
                lost_at = self.clock()
                yield LinkEvent(lost_at, "port_lost",
                                {"port": self.device, "error": short_error(exc)})
                self._close_port()
                if not self.reconnect or not self._reopen(stop):
                    return
                yield LinkEvent(self.clock(), "port_reopened",
                                {"port": self.device, "gap_s": round(self.clock() - lost_at, 3)})
                while self._pending:  # what detection read, before the HELLO check's reads
                    yield self._pending.pop(0)
                yield from self._confirm_reopened()
                continue
            if chunk is not None:
                yield chunk
        while self._pending:  # stopped while a probe held bytes: they were received
            yield self._pending.pop(0)
        yield from self._drain()

    def _drain(self) -> Iterator[Item]:
        """On stop, what the port already holds (received before the stop: recorded too)."""
        try:
            while self._ser is not None and self._ser.in_waiting:  # type: ignore[attr-defined]
                chunk = self._read_once()
                if chunk is None:
                    return
                yield chunk
        except (serial.SerialException, OSError):
            return

    def _confirm_reopened(self) -> Iterator[Item]:
        """Ask the reopened port for HELLO. A device path can come back as another
        device (a pty number reused, a different board plugged in): say so in the
        stream rather than silently recording it as the same coordinator. What the
        probe reads is handed out as it is read, not held until the probe ends (a
        recorder killed during the probe keeps it)."""
        try:
            hello, frames = yield from probe_stream(self._read_once, self.request_hello,
                                                    PROBE_TIMEOUT_S)
        except (serial.SerialException, OSError):
            return  # lost again while probing: the next read reports it
        if frames == 0:
            yield LinkEvent(self.clock(), "port_not_coordinator",
                            {"port": self.device,
                             "error": f"no coordinator frame within {PROBE_TIMEOUT_S:g} s"})
            return
        if hello is not None:
            if self.hello is not None and hello.mac != self.hello.mac:
                yield LinkEvent(self.clock(), "coordinator_changed",
                                {"port": self.device, "mac": hello.mac,
                                 "previous_mac": self.hello.mac})
            self.hello = hello

    def _reopen(self, stop: threading.Event) -> bool:
        self._reopening = True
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
