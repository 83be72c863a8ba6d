"""The tick loop: bytes from a source in, one batch of estimates out every tick.

Ticks fall on multiples of the model's tick period on the source's clock (the
session clock for a replay, the CCU's monotonic clock for a port). A reading
is added before any tick at or after its receive time, and a tick is never
computed before every reading up to it has been seen, so a replay gives the
same estimates at any speed. Paced sources (a port, a real-time replay) are
read on a thread, so ticks keep coming when the link falls silent: that
silence is exactly what makes estimates degraded and then absent.

Several coordinators (a MergedSource) each get their own frame decoder. Node ids are
one byte and per coordinator, so a target on link k > 0 is known as
k * LINK_ID_STRIDE + its id; reference ids are the model's and shared by all links.
"""

from __future__ import annotations

import gc
import math
import queue
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host.core.limits import GAP_S
from host.core.roles import ROLE_TARGET
from host.link.protocol import Heading, Hello, Reading
from host.link.source import Item, LinkEvent, StreamDecoder
from host.runtime.estimator import (
    STATUS_DEGRADED,
    STATUS_IMPLAUSIBLE,
    STATUS_NONE,
    LiveEstimator,
    TickResult,
    has_estimate,
)

_END = object()  # the reader thread's "source exhausted" marker
LINK_ID_STRIDE = 256  # target id on link k: k * 256 + its one-byte id on that link


def global_target_id(link: int, node_id: int) -> int:
    return link * LINK_ID_STRIDE + node_id


def settle_heap() -> None:
    """Take everything loaded so far (torch, onnx, the model) out of the cyclic GC's scans.

    The live loop makes thousands of short-lived objects a tick, so the collector runs
    often; a full collection over the ~170 000 start-up objects stalls a tick by
    10-15 ms at a thousand targets. Frozen objects are never scanned (nor freed, and
    they are meant to live as long as the process)."""
    gc.collect()
    gc.freeze()


@dataclass
class RunStats:
    ticks: int = 0
    estimates: int = 0
    degraded: int = 0
    no_estimate: int = 0
    readings: int = 0
    invalid_readings: int = 0  # flagged unassociated / RSSI failure, or implausible: not used
    implausible_readings: int = 0  # of those, flagged valid but outside the chip's range
    unknown_node_readings: int = 0  # valid readings from nodes the model has no place for
    events: list[str] = field(default_factory=list)
    hello: Hello | None = None
    first_t_s: float = math.nan
    last_t_s: float = math.nan
    tick_ms: list[float] = field(default_factory=list)  # each tick's work: model + outputs
    late_ticks: int = 0  # paced: finished more than one tick period after it was due
    implausible: int = 0  # target rows whose RSSI the references cannot show: no estimate
    gaps_skipped: int = 0  # jumps of more than GAP_S between items: no ticks through them
    gap_s_skipped: float = 0.0
    headings: int = 0  # HEADING frames of the target boards' gyros
    unusable_headings: int = 0  # of those: not calibrated yet, or flagged faulty: not used

    def tick_percentile_ms(self, q: float) -> float:
        return float(np.percentile(self.tick_ms, q)) if self.tick_ms else math.nan


class TickLoop:
    """Feeds items to a LiveEstimator and hands each tick's result to `on_tick`."""

    def __init__(self, estimator: LiveEstimator, on_tick: Callable[[TickResult], None],
                 on_event: Callable[[str], None] = lambda _: None,
                 on_arrival: Callable[[float], None] | None = None) -> None:
        self.estimator = estimator
        self.on_tick = on_tick
        self.on_event = on_event
        self.on_arrival = on_arrival  # a chunk's receive time, source clock (benchmarks)
        self.tick_s = estimator.model.meta.tick_s
        self.decoders: dict[int, StreamDecoder] = {0: StreamDecoder()}  # one per link
        self.stats = RunStats()
        self._next_tick: float | None = None
        self._hello_links: set[int] = set()
        self._pace: tuple[float, float, float] | None = None  # source t, wall t, speed

    @property
    def decoder(self) -> StreamDecoder:
        """The first link's decoder (the only one with a single coordinator)."""
        return self.decoders[0]

    def frame_counts(self) -> tuple[int, int]:
        """(frames decoded, CRC failures) over every link."""
        stats = [d.stats for d in self.decoders.values()]
        return sum(s.frames_ok for s in stats), sum(s.crc_failures for s in stats)

    # --- one item ---------------------------------------------------------------------

    def _tick_until(self, t_s: float) -> float:
        """Emit every tick strictly before t_s (readings at t_s belong to the tick at t_s);
        past a gap of more than GAP_S, tick on from t_s instead (the seconds skipped)."""
        if self._next_tick is None:
            self._next_tick = math.ceil(t_s / self.tick_s) * self.tick_s
        skipped = 0.0
        if t_s - self._next_tick > GAP_S:  # a stopped recorder, a clock jump: not 10^6 ticks
            resume = math.ceil(t_s / self.tick_s) * self.tick_s
            skipped = resume - self._next_tick
            self.stats.gaps_skipped += 1
            self.stats.gap_s_skipped += skipped
            text = f"time gap: {skipped:.1f} s without data skipped (no ticks through it)"
            self.stats.events.append(text)
            self.on_event(text)
            self._next_tick = resume
        while self._next_tick < t_s:
            self.emit_tick()
        return skipped

    def emit_tick(self) -> None:
        assert self._next_tick is not None
        started = time.perf_counter()
        result = self.estimator.tick(self._next_tick)
        for note in self.estimator.take_heading_notes():
            self.on_event(f"heading: {note}")
        s = self.stats
        s.ticks += 1
        s.no_estimate += int((result.status == STATUS_NONE).sum())
        s.degraded += int((result.status == STATUS_DEGRADED).sum())
        s.implausible += int((result.status == STATUS_IMPLAUSIBLE).sum())
        s.estimates += int(has_estimate(result.status).sum())
        self.on_tick(result)
        s.tick_ms.append((time.perf_counter() - started) * 1e3)
        if self._pace is not None:
            t0, wall0, speed = self._pace
            if time.monotonic() > wall0 + (self._next_tick - t0 + self.tick_s) / speed:
                s.late_ticks += 1
        self._next_tick = round((self._next_tick + self.tick_s) / self.tick_s) * self.tick_s

    def feed(self, item: Item) -> float:
        """Take one item; the seconds of a gap skipped before it (0.0 mostly)."""
        skipped = self._tick_until(item.t_s)
        if math.isnan(self.stats.first_t_s):
            self.stats.first_t_s = item.t_s
        self.stats.last_t_s = item.t_s
        if isinstance(item, LinkEvent):
            text = f"link: {item.name} " + " ".join(f"{k}={v}" for k, v in item.fields.items())
            self.stats.events.append(text.strip())
            self.on_event(text.strip())
        elif self.on_arrival is not None:
            self.on_arrival(item.t_s)
        decoder = self.decoders.get(item.link)
        if decoder is None:
            decoder = self.decoders[item.link] = StreamDecoder()
        for t_s, msg in decoder.feed(item):
            self._handle(t_s, msg, item.link)
        return skipped

    def _handle(self, t_s: float, msg: Any, link: int = 0) -> None:
        if isinstance(msg, Reading):
            self.stats.readings += 1
            if not msg.valid:
                self.stats.invalid_readings += 1
                if msg.associated and not msg.rssi_failed:
                    self.stats.implausible_readings += 1
                return
            target = msg.role == ROLE_TARGET
            node_id = global_target_id(link, msg.node_id) if target else msg.node_id
            strays = len(self.estimator.ignored_target_ids)
            self.estimator.add(t_s, node_id, float(msg.rssi_dbm), is_target=target)
            if len(self.estimator.ignored_target_ids) > strays:  # said once per id
                self.on_event(f"target {node_id} is not in the layout: its readings are "
                              "ignored (counted in the summary)")
            self.stats.unknown_node_readings = self.estimator.ignored_readings
        elif isinstance(msg, Heading):
            self.stats.headings += 1
            if msg.usable:
                self.estimator.add_heading(t_s, global_target_id(link, msg.node_id),
                                           msg.heading_deg)
            else:
                self.stats.unusable_headings += 1
        elif isinstance(msg, Hello) and link not in self._hello_links:
            self._hello_links.add(link)
            if self.stats.hello is None:
                self.stats.hello = msg
            where = f" (link {link})" if link else ""
            self.on_event(f"coordinator {msg.mac}{where}: firmware {msg.fw_version}, "
                          f"protocol {msg.protocol_version}, WiFi channel {msg.channel}")

    # --- whole sources ----------------------------------------------------------------

    def run_fast(self, items: Iterator[Item]) -> None:
        """As fast as the data comes: ticks are driven by the items' own times."""
        for item in items:
            self.feed(item)

    def run_paced(self, items: Callable[[threading.Event], Iterator[Item]],
                  stop: threading.Event, start_t_s: float | None = None,
                  speed: float = 1.0) -> None:
        """In (scaled) real time: a tick is due when its time has come on the wall clock,
        data or no data. `start_t_s` is the source-clock time of now (None: the first
        item's time, as for a replay)."""
        inbox: queue.Queue[Any] = queue.Queue()
        reader = threading.Thread(target=_pump, args=(items, stop, inbox), daemon=True)
        reader.start()
        origin = None if start_t_s is None else (start_t_s, time.monotonic())
        self._pace = None if origin is None else (*origin, speed)
        try:
            while not stop.is_set():
                if origin is None:
                    item = inbox.get()
                    if item is _END:
                        return
                    if isinstance(item, Exception):
                        raise item
                    origin = (item.t_s, time.monotonic())
                    self._pace = (*origin, speed)
                    self.feed(item)
                    continue
                if self._next_tick is None:
                    self._next_tick = math.ceil(origin[0] / self.tick_s) * self.tick_s
                due = origin[1] + (self._next_tick - origin[0]) / speed
                try:
                    item = inbox.get(timeout=max(0.0, due - time.monotonic()))
                except queue.Empty:
                    self.emit_tick()
                    continue
                if item is _END:
                    return
                if isinstance(item, Exception):
                    raise item
                if skipped := self.feed(item):  # the pacing resumes after the gap
                    origin = (origin[0] + skipped, origin[1])
                    self._pace = (*origin, speed)
        finally:
            stop.set()
            reader.join(timeout=1.0)


def _pump(items: Callable[[threading.Event], Iterator[Item]], stop: threading.Event,
          inbox: queue.Queue[Any]) -> None:
    try:
        for item in items(stop):
            inbox.put(item)
            if stop.is_set():
                break
    except Exception as exc:  # handed to the tick loop, which raises it where it can be seen
        inbox.put(exc)
    finally:
        inbox.put(_END)
