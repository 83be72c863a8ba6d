"""Finding the coordinator: which USB adapter answers like one, and the probe that tells."""

from __future__ import annotations

import time
from collections.abc import Callable, Generator
from dataclasses import dataclass

import serial
import serial.tools.list_ports

from host.link.port_io import open_serial, read_chunk, short_error
from host.link.protocol import FrameDecoder, Hello, HelloRequest, encode_frame
from host.link.source import Chunk, Clock, Item, LinkError, monotonic_clock

DEFAULT_BAUD = 115200  # the coordinator's default (docs/protocol.md)
# USB-serial bridges used on ESP8266 boards: Silicon Labs CP210x and WCH CH340.
COORDINATOR_USB_IDS = {(0x10C4, 0xEA60): "CP210x", (0x1A86, 0x7523): "CH340"}
PROBE_TIMEOUT_S = 2.0  # a coordinator sends READINGs at ~100 Hz and answers HELLO at once
# A coordinator that is booting (opening the port resets an ESP8266 through DTR)
# misses a request sent at once; ask again this often while probing.
REQUEST_REPEAT_S = 0.4
# Once a valid frame proved a coordinator, wait this much longer for its HELLO.
HELLO_GRACE_S = 1.0


def probe_stream(read_once: Callable[[], Chunk | None], request: Callable[[], None],
                 timeout_s: float, hello_grace_s: float = HELLO_GRACE_S
                 ) -> Generator[Chunk, None, tuple[Hello | None, int]]:
    """Ask for HELLO and read until it arrives (or the timeout, counting valid frames;
    once a valid frame has come, wait at most `hello_grace_s` more for the HELLO),
    yielding every chunk the moment it is read: a caller that records them holds
    nothing back while the probe runs. Returns (the HELLO or None, valid frames)."""
    # Treat the first byte as a frame start: a port opened mid-frame costs this
    # throwaway decoder one CRC failure, a port opened at a frame start keeps it.
    decoder = FrameDecoder(start_synced=True)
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
        yield chunk
        for msg in decoder.feed(chunk.data):
            if isinstance(msg, Hello):
                hello = msg
        if decoder.stats.frames_ok and hello is None:
            deadline = min(deadline, now + hello_grace_s)
    return hello, decoder.stats.frames_ok


def read_for_frames(read_once: Callable[[], Chunk | None], request: Callable[[], None],
                    timeout_s: float, hello_grace_s: float = HELLO_GRACE_S
                    ) -> tuple[list[Chunk], Hello | None, int]:
    """`probe_stream` collected: (the chunks read, the HELLO or None, valid frames)."""
    items: list[Chunk] = []
    probe = probe_stream(read_once, request, timeout_s, hello_grace_s)
    while True:
        try:
            items.append(next(probe))
        except StopIteration as done:
            hello, frames = done.value
            return items, hello, frames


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
                     timeout_s: float = PROBE_TIMEOUT_S,
                     hello_grace_s: float = HELLO_GRACE_S) -> DetectedPort:
    """The first CP210x/CH340 adapter that answers like a coordinator. `hello_grace_s`
    0 returns at the first valid frame (the caller asks for HELLO itself)."""
    clock = clock or monotonic_clock()
    candidates = candidate_ports()
    if not candidates:
        seen = ", ".join(sorted(p.device for p in serial.tools.list_ports.comports()))
        raise LinkError("no coordinator found: no CP210x (10C4:EA60) or CH340 (1A86:7523) "
                        f"USB serial adapter is attached (serial ports seen: {seen or 'none'})"
                        "; is the board plugged in? On another adapter, name its port: "
                        "--port /dev/ttyUSB0")
    tried = []
    for device, adapter in candidates:
        try:
            ser = open_serial(device, baud)
        except LinkError as exc:
            tried.append(f"{device}: {exc}")
            continue
        def read_once(ser: serial.SerialBase = ser) -> Chunk | None:
            return read_chunk(ser, clock)

        def request_hello(ser: serial.SerialBase = ser) -> None:
            ser.write(encode_frame(HelloRequest()))

        try:
            items, hello, frames = read_for_frames(read_once, request_hello, timeout_s,
                                                   hello_grace_s)
        except (serial.SerialException, OSError) as exc:
            items, hello, frames = [], None, 0
            tried.append(f"{device}: {short_error(exc)}")
        if frames:
            return DetectedPort(device, adapter, ser, hello, list(items))
        ser.close()
        tried.append(f"{device}: no coordinator frames")
    raise LinkError("no coordinator found among " + "; ".join(tried)
                    + " (is the coordinator's firmware flashed? docs/hardware.md)")
