"""Several coordinators read at once, their items in one stream."""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

from host.link.serial_port import SerialSource
from host.link.source import Item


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
