"""The serial side of a recording: one thread reads the port, one owns raw.bin.

`PortReader` only iterates the source and puts each item (a frozen Chunk or
LinkEvent) on a queue the moment the source yields it; the source hands over what
it reads as it reads it, the HELLO probe after a reconnect included. `RawRecorder`
is the only writer of raw.bin: it writes every item in its own record at once,
fsyncs at least once a second (also while the port is quiet), decodes the stream
for the live counters and publishes them as frozen `LinkSnapshot`s.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from host.collect.rebuild import hello_fields
from host.collect.snapshots import Finished, FirmwareSeen, LinkNotice, LinkSnapshot, Update
from host.link.protocol import Hello, Status
from host.link.rawlog import RawLogWriter
from host.link.source import Clock, Item, LinkEvent, Source, StreamDecoder

SNAPSHOT_INTERVAL_S = 0.1  # counters are published at most this often (and at the end)
IDLE_WAKE_S = 0.1  # a quiet port still gets its fsync on time


@dataclass(frozen=True)
class StopRecording:
    """Put on the item queue after the reader has finished: write the last record, close."""

    reason: str


class PortReader(threading.Thread):
    """Items from the source onto `items`, until the source ends or `stop` is set."""

    def __init__(self, source: Source, items: queue.Queue, updates: queue.Queue[Update],
                 stop: threading.Event, until_s: float | None = None) -> None:
        super().__init__(name="port-reader", daemon=True)
        self.source, self.items, self.updates, self.stop = source, items, updates, stop
        self.until_s = until_s  # session time to stop at (--duration), exactly

    def run(self) -> None:
        error, reason = None, "source ended"
        try:
            for item in self.source.items(self.stop):
                self.items.put(item)  # received, so recorded, even the one past the end
                if self.until_s is not None and item.t_s >= self.until_s:
                    reason = "duration reached"  # a fast replay gets there between polls
                    break
        except Exception as exc:  # noqa: BLE001 - reported by the supervisor
            error = f"serial reader stopped: {exc}"
        self.updates.put(Finished("reader", error, reason))


class RawRecorder(threading.Thread):
    """The one writer of raw.bin; publishes the decoded counters."""

    def __init__(self, raw: RawLogWriter, items: queue.Queue, updates: queue.Queue[Update],
                 clock: Clock, port: str, known_firmware: bool) -> None:
        super().__init__(name="raw-writer", daemon=True)
        self.raw, self.items, self.updates, self.clock = raw, items, updates, clock
        self.port = port
        self.decoder = StreamDecoder()
        self._firmware_sent = known_firmware
        self._port_losses = 0
        self._status: Status | None = None
        self._t_s = 0.0
        self._next_snapshot = 0.0

    def run(self) -> None:
        self._t_s = self.clock()
        self.raw.write_event(self._t_s, "recording_started", port=self.port)
        reason, error = "error", None
        try:
            while True:
                try:
                    item = self.items.get(timeout=IDLE_WAKE_S)
                except queue.Empty:
                    self.raw.sync_if_due()
                    continue
                if isinstance(item, StopRecording):
                    reason = item.reason
                    break
                self._write(item)
        except Exception as exc:  # noqa: BLE001 - a full disk, say: the supervisor stops
            error = _write_failed(self.raw.path, exc)
        finally:
            try:
                self._t_s = max(self._t_s, self.clock())
                self.raw.write_event(self._t_s, "recording_stopped", reason=reason)
                self.raw.close()
            except OSError as exc:
                error = error or _write_failed(self.raw.path, exc)
            self.updates.put(self.snapshot())
            self.updates.put(Finished("serial", error))

    def _write(self, item: Item) -> None:
        if isinstance(item, LinkEvent):
            self.raw.write_event(item.t_s, item.name, **item.fields)
            self._port_losses += item.name == "port_lost"
            self.updates.put(LinkNotice(f"{item.name}: " + ", ".join(
                f"{k}={v}" for k, v in item.fields.items())))
        else:
            self.raw.write_serial(item.t_s, item.data)
        self._t_s = max(self._t_s, item.t_s)
        for _, msg in self.decoder.feed(item):
            if isinstance(msg, Status):
                self._status = msg
            elif isinstance(msg, Hello) and not self._firmware_sent:
                self._firmware_sent = True
                self.updates.put(FirmwareSeen(tuple(hello_fields(msg).items())))
        now = time.monotonic()
        if now >= self._next_snapshot or isinstance(item, LinkEvent):
            self._next_snapshot = now + SNAPSHOT_INTERVAL_S
            self.updates.put(self.snapshot())

    def snapshot(self) -> LinkSnapshot:
        st = self.decoder.stats
        status = self._status
        return LinkSnapshot(
            t_s=self._t_s, raw_bytes=self.raw.bytes_written, serial_bytes=st.bytes_fed,
            frames_ok=st.frames_ok, readings_per_node=tuple(sorted(st.readings_per_node.items())),
            seq_gaps=tuple(sorted(st.seq_gaps.items())), crc_failures=st.crc_failures,
            port_losses=self._port_losses,
            coordinator_dropped=(sum(n.dropped for n in status.nodes)
                                 if status is not None else None),
            coordinator_overflows=(status.ring_overflows + status.serial_overflows
                                   if status is not None else None))


def _write_failed(path: Path, exc: BaseException) -> str:
    why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
    return f"{path}: write failed ({why}); every record before it is kept"
