"""The camera side of a recording: one thread tracks frames and owns camera.csv.

Each tracked frame becomes one row, appended and flushed at once through
`host.core.session.CameraAppender` (the session format's own writer); the
tracker's counters go to the supervisor as frozen `CameraSnapshot`s.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path

from host.collect.snapshots import CameraSnapshot, Finished, Update
from host.core.camera_file import CameraAppender
from host.link.camera import CameraTracker
from host.link.frame_source import FrameSource

SNAPSHOT_INTERVAL_S = 0.2


class CameraPump(threading.Thread):
    """Tracks frames from a camera source into camera.csv until told to stop."""

    def __init__(self, source: FrameSource, tracker: CameraTracker, path: Path,
                 updates: queue.Queue[Update], stop: threading.Event) -> None:
        super().__init__(name="camera", daemon=True)
        self.source, self.tracker, self.updates, self.stop = source, tracker, updates, stop
        self.writer = CameraAppender(path)

    def _snapshot(self, error: str | None = None) -> CameraSnapshot:
        ts = self.tracker.stats
        return CameraSnapshot(frames=ts.frames, detections=ts.detections, markers=ts.markers,
                              error=error)

    def run(self) -> None:
        error = None
        next_snapshot = 0.0
        try:
            for t_s, frame in self.source.frames():
                if self.stop.is_set():
                    break
                sample, _ = self.tracker.track(t_s, frame)
                self.writer.append(sample)
                now = time.monotonic()
                if now >= next_snapshot:
                    next_snapshot = now + SNAPSHOT_INTERVAL_S
                    self.updates.put(self._snapshot())
        except Exception as exc:  # noqa: BLE001 - report, keep the serial recording going
            error = f"camera stopped: {exc}"
        finally:
            self.writer.close()
            self.source.close()
            self.updates.put(self._snapshot(error))
            self.updates.put(Finished("camera", error))
