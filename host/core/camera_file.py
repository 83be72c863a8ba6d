"""camera.csv: the camera's track of the robot (position, quality and heading), read and
written as docs/recording.md specifies; the other files of a session are in
host.core.session."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host.core.csv_rows import camera_heading, check_times, csv_rows, format_float, parse_row
from host.core.errors import SessionError

HEADING_SOURCES = ("marker", "motion", "imported", "none")


@dataclass(frozen=True)
class CameraSample:
    """One camera frame's report on the robot.

    Heading convention (docs/recording.md): degrees in [0, 360), counter-clockwise
    from the arena's +x axis towards +y (the direction the robot's front faces, in
    the arena frame, not in pixels). `heading_source` says where it came from:
    "marker" (the ArUco marker's orientation), "motion" (the direction the red
    patch moved in: the robot's travel, which is its front only when it drives
    forwards), "imported" (another system's logged heading, such as the `angle` of the
    authors' raw logs, in that system's convention) or "none" (NaN heading)."""

    t_s: float
    x_m: float
    y_m: float
    quality: float  # 0 = no trusted detection (a gap), 1 = best
    heading_deg: float = math.nan
    marker_id: int | None = None  # the ArUco marker seen, if the position came from one
    heading_source: str = "none"


CAMERA_COLUMNS = ("t_s", "x_m", "y_m", "quality", "heading_deg", "marker_id",
                  "heading_source")
CAMERA_COLUMNS_V1 = CAMERA_COLUMNS[:4]  # before the heading: still read


def wrap_heading(deg: float) -> float:
    """`deg` in [0, 360) as written to camera.csv (two decimals; NaN stays NaN)."""
    if math.isnan(deg):
        return deg
    wrapped = round(deg % 360.0, 2)
    return 0.0 if wrapped >= 360.0 else wrapped


def _camera_row(s: CameraSample) -> list[str]:
    heading = wrap_heading(s.heading_deg)
    return [format_float(s.t_s), format_float(s.x_m), format_float(s.y_m), format_float(s.quality),
            "" if math.isnan(heading) else f"{heading:.2f}",
            "" if s.marker_id is None else str(s.marker_id), s.heading_source]


def write_camera(path: Path, samples: list[CameraSample]) -> None:
    with CameraAppender(path) as appender:
        for s in samples:
            appender.append(s, flush=False)


class CameraAppender:
    """camera.csv written row by row (the recorder's camera thread): the same format as
    `write_camera`, each row flushed to the OS as it is appended, so a killed recorder
    leaves at most a torn last row (which `host.collect rebuild` drops)."""

    def __init__(self, path: Path) -> None:
        self._f = open(path, "w", newline="")
        self._csv = csv.writer(self._f, lineterminator="\n")
        self._csv.writerow(CAMERA_COLUMNS)
        self._f.flush()

    def append(self, sample: CameraSample, flush: bool = True) -> None:
        self._csv.writerow(_camera_row(sample))
        if flush:
            self._f.flush()

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> CameraAppender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_camera(path: Path, torn_tail_ok: bool = False) -> list[CameraSample]:
    """camera.csv, checked: the columns (CAMERA_COLUMNS, or the four of CAMERA_COLUMNS_V1
    that files from before the heading have), numbers, finite ordered t_s, quality in
    0..1, the heading as `csv_rows.camera_heading` checks it (`torn_tail_ok`: a last row without
    its newline is dropped, not refused)."""
    path = Path(path)
    header, rows = csv_rows(path, torn_tail_ok)
    if header not in (list(CAMERA_COLUMNS), list(CAMERA_COLUMNS_V1)):
        raise SessionError(f"unexpected camera columns {header[:8]}", path, 1)
    with_heading = len(header) == len(CAMERA_COLUMNS)
    samples = []
    for line, row in rows:
        if len(row) != len(header):
            raise SessionError(f"{len(row)} fields, expected {len(header)}", path, line)
        t_s, x_m, y_m, quality = parse_row(path, line, row[:4], 4)
        if not (0.0 <= quality <= 1.0):
            raise SessionError(f"quality {quality:g} is not within 0..1", path, line)
        heading = camera_heading(path, line, HEADING_SOURCES, row[4:]) if with_heading else (
            math.nan, None, "none")
        samples.append(CameraSample(t_s, x_m, y_m, quality, *heading))
    lines = [line for line, _ in rows]
    check_times(path, np.array([s.t_s for s in samples], dtype=np.float64), lines)
    return samples
