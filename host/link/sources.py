"""The source a user names on the command line: a recording, a port, or auto-detect."""

from __future__ import annotations

from pathlib import Path

from host.link.detect import DEFAULT_BAUD
from host.link.replay import ReplaySource, is_recording
from host.link.serial_port import SerialSource
from host.link.source import Clock


def open_source(spec: str | None, baud: int = DEFAULT_BAUD, clock: Clock | None = None,
                speed: float | None = 1.0, reconnect: bool = True) -> SerialSource | ReplaySource:
    """The source a user named: a recording, a port/URL/glob, or None for auto-detect.
    The caller still calls .open() (which raises LinkError with a one-line reason)."""
    if spec is not None and (is_recording(spec) or Path(spec).is_dir()):
        return ReplaySource(spec, speed=speed)  # a directory is never a serial port
    return SerialSource(spec, baud=baud, clock=clock, reconnect=reconnect)
