"""Ctrl-C as a request to stop a run, not an exception wherever it lands.

Python turns SIGINT into a KeyboardInterrupt at whatever line the main thread is on.
In the tick loop that is caught and the run sums up; but a Ctrl-C a moment earlier
(the live outputs already connected, the loop not yet started) or later (while the
summary is being written) escaped it, and the run ended with no summary and its MQTT
and web outputs not closed. While `stop_requests` is in force, the first Ctrl-C only
sets `stop` (the loop ends at its next tick, the summary follows); a second one
raises KeyboardInterrupt as before, for a run that does not stop.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType


@contextlib.contextmanager
def stop_requests(stop: threading.Event) -> Iterator[threading.Event]:
    """Within the block, SIGINT sets `stop`; yields an event set once it has. Where no
    handler can be installed (not the main thread) Ctrl-C stays an exception."""
    requested = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield requested
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        if requested.is_set():  # the second Ctrl-C: at once
            raise KeyboardInterrupt
        requested.set()
        stop.set()

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield requested
    finally:
        signal.signal(signal.SIGINT, previous)
