"""Importer for the authors' raw (unsorted) coordinator logs.

One row per camera frame: the robot's x, y (cm) and heading (degrees) from the
ceiling camera, the logger's times, and the five (node id, RSSI) pairs the
coordinator last saw, in whatever slot order they arrived:

    x,y,angle,ID,dt,T,obj0,rssi0,obj1,rssi1,obj2,rssi2,obj3,rssi3,obj4,rssi4

RSSI is a positive magnitude (57 means -57 dBm). Their serial link had no
framing or checksum, so some rows are corrupt; the authors' own rules refuse a
row whose obj ids are not a permutation of 0-4, whose RSSI is <= 0 anywhere, or
whose x or y is >= 999 (the camera's "not found"). Recordings were appended to
one file, so T restarts inside a file: each run of increasing T is its own
session. Unlike the sorted files, the times here are the rows' own, and the
distance is computed from the router position given (default the authors'
(0, 137.6) cm).
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from host.core.camera_file import CameraSample, write_camera
from host.core.session import (
    CAMERA_FILE,
    TICKS_FILE,
    NodeInfo,
    Point,
    SessionError,
    SessionMeta,
    TickTable,
    write_meta,
    write_ticks,
)

RAW_COLUMNS = ["x", "y", "angle", "ID", "dt", "T",
               *(f"{k}{i}" for i in range(5) for k in ("obj", "rssi"))]
NODE_IDS = (0, 1, 2, 3, 4)
ROUTER_CM = (0.0, 137.6)  # the authors' sorting script's router position, camera frame
NOT_FOUND_CM = 999.0  # the camera's x or y at or above this: no detection
MAX_RSSI = 128.0  # a magnitude above this is no RSSI the chip reports (|int8|)
# Why a row is refused, in the order the rules are tried (a row counts under the first).
BAD_IDS = "obj ids not a permutation of 0-4"
BAD_RSSI = "an RSSI <= 0"
BAD_XY = "x or y >= 999"
SHORT_RUN = "in a run of increasing T with fewer than 2 usable rows"
REASONS = (BAD_IDS, BAD_RSSI, BAD_XY, SHORT_RUN)
_USED = ("x", "y", "angle", "T", *(f"{k}{i}" for i in range(5) for k in ("obj", "rssi")))


@dataclass(frozen=True)
class RawRow:
    line: int
    x_cm: float
    y_cm: float
    angle_deg: float
    t_s: float
    obj: tuple[float, ...]  # as logged, slot by slot
    rssi: tuple[float, ...]


@dataclass
class RawRun:
    """One recording inside the file: its usable rows (the first and last line it spans)."""

    first_line: int
    last_line: int
    rows: list[RawRow] = field(default_factory=list)


@dataclass
class RawImport:
    """What one raw log gave: a session per run, and the rows refused, by reason."""

    source: Path
    sessions: list[tuple[Path, int, float]]  # (directory, rows kept, seconds spanned)
    refused: Counter[str]
    rows_read: int

    @property
    def kept(self) -> int:
        return sum(n for _, n, _ in self.sessions)


def is_raw_header(header: list[str] | None) -> bool:
    return header == RAW_COLUMNS


def number_field(text: str, column: str, path: Path, line: int,
                 empty_ok: bool = False) -> float:
    """One numeric field of the authors' files (raw logs and sorted CSVs alike): finite,
    or a one-line SessionError naming the file, line and column; NaN for an empty field
    where `empty_ok`."""
    if text == "" and empty_ok:
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise SessionError(f"{column} {text[:40]!r} is not a number", path, line) from None
    if not math.isfinite(value):
        raise SessionError(f"{column} {text[:40]!r} is not finite", path, line)
    return value


def _parse(path: Path, line: int, fields: list[str]) -> RawRow:
    if len(fields) != len(RAW_COLUMNS):
        raise SessionError(f"{len(fields)} fields, expected {len(RAW_COLUMNS)}", path, line)
    v = {c: number_field(fields[RAW_COLUMNS.index(c)].strip(), c, path, line) for c in _USED}
    return RawRow(line, v["x"], v["y"], v["angle"], v["T"],
                  tuple(v[f"obj{i}"] for i in range(5)), tuple(v[f"rssi{i}"] for i in range(5)))


def refusal(row: RawRow, path: Path) -> str | None:
    """The authors' rule a row breaks (None: usable). An RSSI magnitude the chip cannot
    report (> 128) breaks no rule of theirs but is no reading: the file is refused."""
    if sorted(row.obj) != list(NODE_IDS):
        return BAD_IDS
    if min(row.rssi) <= 0:
        return BAD_RSSI
    if row.x_cm >= NOT_FOUND_CM or row.y_cm >= NOT_FOUND_CM:
        return BAD_XY
    if max(row.rssi) > MAX_RSSI:
        raise SessionError(f"RSSI {max(row.rssi):g} is not an RSSI (-dBm, 1..128)", path,
                           row.line)
    return None


def read_raw_runs(path: Path) -> tuple[list[RawRun], Counter[str], int]:
    """The file's runs of increasing T (usable rows only), refusals by reason, rows read."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if not is_raw_header(header):
                raise SessionError(f"not a sankhe2019 raw log (columns "
                                   f"{None if header is None else header[:16]}, expected "
                                   f"{RAW_COLUMNS})", path, 1)
            rows = [_parse(path, reader.line_num, r) for r in reader if r]
    except UnicodeDecodeError as exc:
        raise SessionError(f"not UTF-8 text ({exc.reason})", path) from None
    except csv.Error as exc:
        raise SessionError(f"unreadable CSV ({exc})", path, reader.line_num) from None
    refused: Counter[str] = Counter()
    runs: list[RawRun] = []
    previous_t = math.inf
    for row in rows:
        # T is the logger's clock on every row, corrupt or not: a step back starts a
        # recording appended to the file.
        if row.t_s < previous_t:
            runs.append(RawRun(row.line, row.line))
        previous_t = row.t_s
        runs[-1].last_line = row.line
        reason = refusal(row, path)
        if reason is None:
            runs[-1].rows.append(row)
        else:
            refused[reason] += 1
    for run in runs:
        if 0 < len(run.rows) < 2:
            refused[SHORT_RUN] += len(run.rows)
    usable = [run for run in runs if len(run.rows) >= 2]
    if not usable:
        raise SessionError(f"{len(rows)} data row(s), no run of increasing T with two usable "
                           f"rows: nothing to import", path)
    return usable, refused, len(rows)


def _run_table(run: RawRun, router_cm: tuple[float, float]) -> TickTable:
    n = len(run.rows)
    rssi = np.empty((n, len(NODE_IDS)), dtype=np.float32)
    for k, row in enumerate(run.rows):
        for obj, value in zip(row.obj, row.rssi, strict=True):
            rssi[k, int(obj)] = -value  # the slot order is arbitrary: place by node id
    x_cm = np.array([r.x_cm for r in run.rows])
    y_cm = np.array([r.y_cm for r in run.rows])
    t = np.array([r.t_s for r in run.rows])
    return TickTable(
        t_s=t - t[0], node_ids=NODE_IDS, rssi_dbm=rssi,
        # Held values with no arrival times, as in the sorted files: age unknown.
        age_s=np.full((n, len(NODE_IDS)), np.nan, dtype=np.float32),
        distance_m=np.hypot(x_cm - router_cm[0], y_cm - router_cm[1]) / 100.0,
        x_m=x_cm / 100.0, y_m=y_cm / 100.0)


def _run_camera(run: RawRun, t0: float) -> list[CameraSample]:
    # Their angle in their camera's convention (its sign and zero are not documented);
    # the heading statistics do not depend on either (harmonics with free phases).
    return [CameraSample(r.t_s - t0, r.x_cm / 100.0, r.y_cm / 100.0, 1.0, r.angle_deg,
                         None, "imported") for r in run.rows]


def import_raw(path: Path, out_dir: Path, name: str | None, router_cm: tuple[float, float],
               nodes: list[NodeInfo]) -> RawImport:
    """Every run of the log as a session: `out_dir` itself when the file holds one run,
    `out_dir/run1`, `out_dir/run2`, ... when it holds several."""
    runs, refused, rows_read = read_raw_runs(path)
    stem = name or path.stem
    sessions = []
    for k, run in enumerate(runs, start=1):
        out = out_dir if len(runs) == 1 else out_dir / f"run{k}"
        table = _run_table(run, router_cm)
        steps = np.diff(table.t_s)
        meta = SessionMeta(
            name=stem if len(runs) == 1 else f"{stem} run{k}",
            source="import:sankhe2019",
            # The median kept-row step, as the sorted files' tick_s (the mean is longer:
            # refused rows and camera drop-outs leave gaps).
            tick_s=round(float(np.median(steps[steps > 0])), 4) if (steps > 0).any() else 1.0,
            wap=Point(router_cm[0] / 100.0, router_cm[1] / 100.0),
            nodes=nodes,
            camera={"source": "authors' ceiling camera", "filtered": False,
                    "heading": "the log's angle column, degrees"},
            extra={"source_file": path.name, "format": "raw log", "rows": len(table),
                   "lines": [run.first_line, run.last_line], "run": k, "runs": len(runs),
                   "router_cm": list(router_cm),
                   "distance": "camera x, y to the router, unfiltered",
                   "age": "unknown: values are held until the node reports again"},
        )
        write_meta(out, meta)
        write_ticks(out / TICKS_FILE, table)
        write_camera(out / CAMERA_FILE, _run_camera(run, run.rows[0].t_s))
        sessions.append((out, len(table), float(table.t_s[-1])))
    return RawImport(path, sessions, refused, rows_read)
