"""Coordinator byte streams (SIL-recorded), and a pseudo-terminal that plays them as a device."""

from __future__ import annotations

import os
import threading
import time
import tty
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host.link.protocol import (
    FLAG_ASSOCIATED,
    FLAG_BOOT,
    FLAG_CHANGED,
    Hello,
    Message,
    Reading,
    Status,
    decode_all,
    encode_frame,
)
from host.link.rawlog import KIND_SERIAL, read_raw_log

DATA_DIR = Path(__file__).resolve().parents[1] / "data"  # tests/data
NODE_IDS = (0, 1, 2, 3, 4)


@dataclass
class Stream:
    chunks: list[tuple[float, bytes]]  # (host receive time, bytes)
    messages: list[Message]
    true_coord_to_host: tuple[float, float]  # offset, rate of the simulated clocks

    @property
    def data(self) -> bytes:
        return b"".join(c for _, c in self.chunks)

    @property
    def readings(self) -> list[Reading]:
        return [m for m in self.messages if isinstance(m, Reading)]


def coordinator_stream(seconds: float, seed: int = 0, boot_ms: int = 5000,
                       rate: float = 1.00005, mean_delay_s: float = 0.004) -> Stream:
    """A clean coordinator stream: every message, USB delay >= 1 ms, 1 ms USB polls."""
    rng = np.random.default_rng(seed)
    offset = 0.2 - rate * boot_ms / 1000.0  # host time 0.2 s at coordinator boot
    events: list[tuple[int, Message]] = [
        (boot_ms, Hello(1, 0, 0, 1, 6, "5c:cf:7f:01:02:03", boot_ms, 115200, 0))]
    rssi = {n: -50 - 5 * n for n in NODE_IDS}
    n_samples = int(seconds / 0.05)
    for k in range(n_samples):
        for n in NODE_IDS:
            coord_ms = boot_ms + 20 + 50 * k + 7 * n + int(rng.integers(0, 3))
            new = int(np.clip(rssi[n] + rng.integers(-2, 3), -90, -30))
            flags = FLAG_ASSOCIATED | (FLAG_CHANGED if new != rssi[n] else 0)
            flags |= FLAG_BOOT if k == 0 else 0
            rssi[n] = new
            events.append((coord_ms, Reading(n, "target" if n == 0 else "reference", k,
                                             coord_ms - 3, new, flags, coord_ms)))
        if k % 20 == 19:
            events.append((boot_ms + 50 * k + 45, Status(boot_ms + 50 * k + 45, 6, 0, 0, 0)))
    events.sort(key=lambda e: e[0])
    chunks: list[tuple[float, bytes]] = []
    for coord_ms, msg in events:
        host_t = offset + rate * coord_ms / 1000.0 + 0.001 + rng.exponential(mean_delay_s)
        host_t = max(host_t, chunks[-1][0] if chunks else 0.0)  # bytes arrive in order
        # The driver hands over whatever arrived within the same 1 ms poll.
        if chunks and host_t - chunks[-1][0] < 0.001:
            chunks[-1] = (chunks[-1][0], chunks[-1][1] + encode_frame(msg))
        else:
            chunks.append((round(host_t, 4), encode_frame(msg)))
    return Stream(chunks, [m for _, m in events], (offset, rate))


def recorded_stream(name: str) -> Stream | None:
    """A SIL capture from tests/data (None when the firmware has not produced it)."""
    path = DATA_DIR / name
    if not path.is_file():
        return None
    contents = read_raw_log(path)
    chunks = [(r.t_s, r.payload) for r in contents.records if r.kind == KIND_SERIAL]
    messages, _ = decode_all(b"".join(c for _, c in chunks))
    return Stream(chunks, messages, (0.0, 1.0))


class PtyDevice:
    """A pty pair standing in for a USB serial adapter, reached through `link`."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.master = -1
        self.slave = -1
        self.written = 0
        self.plug()

    def plug(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line editing, before any byte is written
        tmp = self.link.with_name(self.link.name + ".new")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(os.ttyname(self.slave))
        os.replace(tmp, self.link)

    def unplug(self) -> None:
        # udev removes the by-id link with the device; a dangling link would let
        # the recorder open whatever process gets this pty number next.
        self.link.unlink(missing_ok=True)
        os.close(self.master)
        os.close(self.slave)
        self.master = self.slave = -1

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self.master, view):]
        self.written += len(data)

    def drain_input(self) -> bytes:
        """What the recorder wrote to the device (e.g. HELLO requests), non-blocking."""
        os.set_blocking(self.master, False)
        try:
            return os.read(self.master, 65536)
        except (BlockingIOError, OSError):
            return b""
        finally:
            os.set_blocking(self.master, True)

    def close(self) -> None:
        if self.master >= 0:
            self.unplug()
        self.link.unlink(missing_ok=True)


class Player(threading.Thread):
    """Writes a stream's chunks into a PtyDevice with their timing scaled by 1/speed;
    `sent` holds (wall time, bytes so far) after every chunk."""

    def __init__(self, device: PtyDevice, chunks: list[tuple[float, bytes]],
                 speed: float = 1.0) -> None:
        super().__init__(daemon=True)
        self.device, self.chunks, self.speed = device, chunks, speed
        self.sent: list[tuple[float, int]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        start = time.monotonic()
        first = self.chunks[0][0] if self.chunks else 0.0
        total = 0
        for t, data in self.chunks:
            due = start + (t - first) / self.speed
            if self.stop.wait(max(0.0, due - time.monotonic())):
                return
            try:
                self.device.write(data)
            except OSError:
                return
            total += len(data)
            self.sent.append((time.monotonic(), total))
