"""What the recorder's threads tell each other: frozen snapshots, passed over a queue.

No thread reads another thread's live state. The serial writer (owner of raw.bin)
and the camera pump (owner of camera.csv) each publish an immutable copy of their
counters; the supervisor on the main thread (owner of session.json and of the
console) reads only these copies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class LinkSnapshot:
    """The serial side's counters as of `t_s` (session time of the last item written)."""

    t_s: float = 0.0
    raw_bytes: int = 0  # raw.bin's size
    serial_bytes: int = 0
    frames_ok: int = 0
    readings_per_node: tuple[tuple[int, int], ...] = ()
    seq_gaps: tuple[tuple[int, int], ...] = ()
    crc_failures: int = 0
    port_losses: int = 0
    coordinator_dropped: int | None = None  # from the coordinator's last STATUS
    coordinator_overflows: int | None = None

    @property
    def readings(self) -> dict[int, int]:
        return dict(self.readings_per_node)

    @property
    def lost_readings(self) -> int:
        return sum(n for _, n in self.seq_gaps)


@dataclass(frozen=True)
class CameraSnapshot:
    frames: int = 0
    detections: int = 0
    markers: int = 0  # of the detections, those from the ArUco marker (with its heading)
    error: str | None = None  # why the camera stopped early, if it did


@dataclass(frozen=True)
class FirmwareSeen:
    """The first HELLO of the recording: the coordinator's firmware, for session.json."""

    items: tuple[tuple[str, Any], ...] = ()

    @property
    def fields(self) -> dict[str, Any]:
        return dict(self.items)


@dataclass(frozen=True)
class LinkNotice:
    """A link event worth a console line (port lost, reopened, ...)."""

    text: str


@dataclass(frozen=True)
class Finished:
    """A thread is done: `who` is "reader", "serial" or "camera"; `error` says why early;
    `reason` is why the recording should end ("source ended", "duration reached")."""

    who: str
    error: str | None = None
    reason: str | None = None


Update = LinkSnapshot | CameraSnapshot | FirmwareSeen | LinkNotice | Finished
