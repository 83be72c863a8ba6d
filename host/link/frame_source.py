"""Frames from a camera (a device index) or a video file, each with its time on the
session clock: what host.collect's camera pump and calibration read."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from host.link.camera import CameraError


def _why_not_open(spec: str, is_device: bool) -> str:
    """What a camera that OpenCV cannot open most likely lacks, and the next step."""
    if not is_device:
        return "cannot open it with OpenCV: not a video it can decode (an .mp4 or .avi?)"
    devices = sorted(str(d) for d in Path("/dev").glob("video*"))
    if not Path(f"/dev/video{spec}").exists() and Path("/dev").is_dir():
        return (f"no /dev/video{spec} (video devices seen: {', '.join(devices) or 'none'}); "
                "is the camera plugged in? `--camera N` picks another index, or give a "
                "video file")
    return ("OpenCV cannot open it: another program may have it open, or you lack "
            "permission (add yourself to the video group: `sudo usermod -aG video $USER`)")


@dataclass
class FrameSource:
    """Frames from a camera (device index) or a video file, with their times.

    A device's frame is stamped by `clock` when it was grabbed. A file's frame
    is stamped by its position in the file, offset by the clock at open, and
    (with `realtime`) delivered no earlier than that time, so a file stands in
    for a live camera alongside a live serial stream."""

    spec: str
    clock: Callable[[], float] | None = None  # session clock; None: time.monotonic
    realtime: bool = True
    size: tuple[int, int] | None = None  # ask a device for this (width, height)

    def __post_init__(self) -> None:
        self.is_device = self.spec.isdigit()
        target: int | str = int(self.spec) if self.is_device else self.spec
        if not self.is_device and not Path(self.spec).is_file():
            raise CameraError(f"camera {self.spec}: no such video file or device index")
        # OpenCV's own warnings (one per backend it tries) would say it twice, in its words
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        self._cap = cv2.VideoCapture(target)
        if not self._cap.isOpened():
            raise CameraError(f"camera {self.spec}: {_why_not_open(self.spec, self.is_device)}")
        if self.size is not None and self.is_device:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.size[0])
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.size[1])
        self.fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self._t_open = self.clock() if self.clock else 0.0

    def frame_size(self) -> tuple[int, int]:
        """(width, height) the source delivers, read from a first frame (a file is
        rewound afterwards, so frames() still starts at its beginning)."""
        ok, frame = self._cap.read()
        if not ok:
            raise CameraError(f"camera {self.spec}: delivered no frame")
        if not self.is_device:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        return int(frame.shape[1]), int(frame.shape[0])

    def frames(self) -> Iterator[tuple[float, np.ndarray]]:
        wall_open = time.monotonic()
        index = 0
        while True:
            ok, frame = self._cap.read()
            if not ok:
                return
            if self.is_device:
                yield (self.clock() if self.clock else time.monotonic()), frame
                continue
            pos_s = index / (self.fps if self.fps > 0 else 20.0)
            index += 1
            if self.realtime:
                delay = wall_open + pos_s - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            yield self._t_open + pos_s, frame

    def close(self) -> None:
        self._cap.release()
