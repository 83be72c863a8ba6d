"""Importer for the recordings the paper's authors released (their `sorted_data`).

Their files hold one row per camera frame: the target's distance to the WAP in
cm and the latest RSSI of each of the five nodes as a positive number (−dBm).
Each row becomes one row of our tick table, unchanged apart from units, so
that nothing the authors recorded is lost or smoothed here (the median filter
on distance belongs to training). Row times come from the `T` column; the
rows where it is empty get times interpolated from their neighbours.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from host.core.session import (
    ROLE_REFERENCE,
    ROLE_TARGET,
    TICKS_FILE,
    NodeInfo,
    Point,
    SessionError,
    SessionMeta,
    TickTable,
    write_meta,
    write_ticks,
)

NODE_IDS = (0, 1, 2, 3, 4)
# The authors' layout in their camera frame (data set README), in metres.
WAP = Point(0.0, 1.376)
REFERENCE_POSITIONS = {1: (2.28, -1.476), 2: (2.28, 1.376), 3: (-1.868, -1.476),
                       4: (-1.868, 1.376)}
EXPECTED_COLUMNS = ["", "distance", "dt", "T", *(f"rssi_{i}" for i in NODE_IDS)]


def layout_nodes() -> list[NodeInfo]:
    nodes = [NodeInfo(node_id=0, role=ROLE_TARGET)]
    nodes += [NodeInfo(node_id=i, role=ROLE_REFERENCE, x_m=x, y_m=y)
              for i, (x, y) in REFERENCE_POSITIONS.items()]
    return nodes


def _median_row_interval(dt_col: list[str]) -> float:
    """Median of the authors' own `dt` column (seconds since the previous row)."""
    steps = [float(v) for v in dt_col if v]
    return round(float(np.median(steps)), 4) if steps else float("nan")


def _fill_times(t_col: list[str]) -> np.ndarray:
    """Session times for every row: T where given, interpolated where empty."""
    t = np.array([float(v) if v else np.nan for v in t_col])
    known = np.flatnonzero(~np.isnan(t))
    if len(known) < 2:
        raise SessionError("fewer than two rows carry a time (column T): cannot time the rows")
    rows = np.arange(len(t))
    median_dt = float(np.median(np.diff(t[known]) / np.diff(known)))
    filled = np.interp(rows, known, t[known])
    # np.interp holds the end values; extend the ends at the median row interval.
    filled[: known[0]] = t[known[0]] - (known[0] - rows[: known[0]]) * median_dt
    filled[known[-1] + 1 :] = t[known[-1]] + (rows[known[-1] + 1 :] - known[-1]) * median_dt
    # One backwards step exists in the authors' data; time must not run backwards.
    return np.maximum.accumulate(filled) - filled[0]


def _read_rows(csv_path: Path) -> list[list[str]]:
    with open(csv_path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header != EXPECTED_COLUMNS:
            raise SessionError(f"{csv_path}: not a sankhe2019 sorted_data file "
                               f"(columns {header}, expected {EXPECTED_COLUMNS})")
        return [row for row in reader if row]


def _table_from_rows(csv_path: Path, rows: list[list[str]]) -> TickTable:
    try:
        distance_m = np.array([float(r[1]) for r in rows]) / 100.0
        rssi = -np.array([[float(v) for v in r[4:9]] for r in rows], dtype=np.float32)
    except (ValueError, IndexError) as exc:
        raise SessionError(f"{csv_path}: malformed row ({exc})") from exc
    n = len(rows)
    return TickTable(
        t_s=_fill_times([r[3] for r in rows]),
        node_ids=NODE_IDS,
        rssi_dbm=rssi.reshape(n, len(NODE_IDS)),
        # The authors' log held each value until the node reported again and
        # kept no arrival times, so the age of a value is unknown.
        age_s=np.full((n, len(NODE_IDS)), np.nan, dtype=np.float32),
        distance_m=distance_m,
        x_m=np.full(n, np.nan),
        y_m=np.full(n, np.nan),
    )


def read_sankhe2019_csv(csv_path: Path) -> TickTable:
    return _table_from_rows(csv_path, _read_rows(csv_path))


def import_sankhe2019(csv_path: Path | str, out_dir: Path | str, name: str | None = None) -> Path:
    """Convert one of the authors' CSV files into a session directory."""
    csv_path, out_dir = Path(csv_path), Path(out_dir)
    rows = _read_rows(csv_path)
    table = _table_from_rows(csv_path, rows)
    meta = SessionMeta(
        name=name or csv_path.stem,
        source="import:sankhe2019",
        # From the rows' own intervals: interpolated row times would pull the
        # median towards the mean interval.
        tick_s=_median_row_interval([r[2] for r in rows]),
        wap=WAP,
        nodes=layout_nodes(),
        camera={"source": "authors' ceiling camera", "filtered": False},
        extra={"source_file": csv_path.name, "rows": len(table),
               "distance": "unfiltered camera distance (the authors median-filtered it, "
                           "kernel 11, before training)",
               "age": "unknown: values are held until the node reports again"},
    )
    write_meta(out_dir, meta)
    write_ticks(out_dir / TICKS_FILE, table)
    return out_dir
