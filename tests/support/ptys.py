"""host.infer as a subprocess: its command, its output lines, and a pty fed a stream."""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
import tty
from pathlib import Path

INFER = [sys.executable, "-m", "host.infer"]


class Lines:
    """Lines of a subprocess's stream, collected on a thread."""

    def __init__(self, stream) -> None:  # noqa: ANN001
        self.q: queue.Queue[str] = queue.Queue()
        self.all: list[str] = []
        threading.Thread(target=self._pump, args=(stream,), daemon=True).start()

    def _pump(self, stream) -> None:  # noqa: ANN001
        for line in stream:
            self.q.put(line)

    def drain(self) -> list[str]:
        """Everything so far, once the process has exited (its pipes are at EOF)."""
        time.sleep(0.2)
        while not self.q.empty():
            self.all.append(self.q.get())
        return self.all

    def wait_for(self, predicate, timeout_s: float) -> list[str]:  # noqa: ANN001
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.q.get(timeout=0.1)
            except queue.Empty:
                continue
            self.all.append(line)
            if predicate(self.all):
                return self.all
        raise AssertionError("timed out; got:\n" + "".join(self.all[-20:]))


def new_pty(link: Path) -> int:
    """A pty pair whose slave `link` points at (atomically); returns the master fd."""
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no line discipline: bytes pass as on a USB serial port
    tmp = link.with_suffix(".new")
    tmp.unlink(missing_ok=True)
    tmp.symlink_to(os.ttyname(slave))
    os.replace(tmp, link)
    os.close(slave)
    return master


def feed(master: int, chunks: list[tuple[float, bytes]], stop: threading.Event) -> None:
    start = time.monotonic()
    for t_s, data in chunks:
        if stop.wait(max(0.0, start + t_s - time.monotonic())):
            return
        try:
            os.write(master, data)
        except OSError:
            return
