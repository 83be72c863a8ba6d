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


def _median_row_interval(dt: np.ndarray, csv_path: Path) -> float:
    """Median of the authors' own `dt` column (seconds since the previous row)."""
    steps = dt[np.isfinite(dt)]
    if not len(steps) or not float(np.median(steps)) > 0:
        raise SessionError("no positive row intervals in column dt", csv_path)
    return round(float(np.median(steps)), 4)


def _fill_times(t: np.ndarray, csv_path: Path) -> np.ndarray:
    """Session times for every row: T where given, interpolated where empty."""
    known = np.flatnonzero(~np.isnan(t))
    if len(known) < 2:
        raise SessionError("fewer than two rows carry a time (column T): cannot time the "
                           "rows", csv_path)
    rows = np.arange(len(t))
    median_dt = float(np.median(np.diff(t[known]) / np.diff(known)))
    filled = np.interp(rows, known, t[known])
    # np.interp holds the end values; extend the ends at the median row interval.
    filled[: known[0]] = t[known[0]] - (known[0] - rows[: known[0]]) * median_dt
    filled[known[-1] + 1 :] = t[known[-1]] + (rows[known[-1] + 1 :] - known[-1]) * median_dt
    # One backwards step exists in the authors' data; time must not run backwards.
    return np.maximum.accumulate(filled) - filled[0]


def _number(text: str, what: str, csv_path: Path, line: int, empty_ok: bool) -> float:
    if text == "" and empty_ok:
        return float("nan")
    try:
        value = float(text)
    except ValueError:
        raise SessionError(f"{what} {text[:40]!r} is not a number", csv_path, line) from None
    if not np.isfinite(value):
        raise SessionError(f"{what} {text[:40]!r} is not finite", csv_path, line)
    return value


def _read_rows(csv_path: Path) -> list[tuple[int, list[str]]]:
    """(line number, row) of every data row, the header checked."""
    try:
        with open(csv_path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header != EXPECTED_COLUMNS:
                raise SessionError(f"not a sankhe2019 sorted_data file (columns "
                                   f"{None if header is None else header[:12]}, expected "
                                   f"{EXPECTED_COLUMNS})", csv_path, 1)
            rows = [(reader.line_num, row) for row in reader if row]
    except UnicodeDecodeError as exc:
        raise SessionError(f"not UTF-8 text ({exc.reason})", csv_path) from None
    except csv.Error as exc:
        raise SessionError(f"unreadable CSV ({exc})", csv_path, reader.line_num) from None
    if len(rows) < 2:
        raise SessionError(f"{len(rows)} data row(s): nothing to import", csv_path)
    return rows


def _table_from_rows(csv_path: Path, rows: list[tuple[int, list[str]]]
                     ) -> tuple[TickTable, np.ndarray]:
    """The tick table and the authors' dt column (NaN where empty)."""
    n = len(rows)
    distance_cm, dt, t = np.empty(n), np.empty(n), np.empty(n)
    rssi = np.empty((n, len(NODE_IDS)), dtype=np.float32)
    for k, (line, r) in enumerate(rows):
        if len(r) != len(EXPECTED_COLUMNS):
            raise SessionError(f"{len(r)} fields, expected {len(EXPECTED_COLUMNS)}",
                               csv_path, line)
        distance_cm[k] = _number(r[1], "distance", csv_path, line, empty_ok=False)
        if distance_cm[k] < 0:
            raise SessionError(f"distance {r[1]!r} is negative", csv_path, line)
        dt[k] = _number(r[2], "dt", csv_path, line, empty_ok=True)
        t[k] = _number(r[3], "T", csv_path, line, empty_ok=True)
        for j, v in enumerate(r[4:9]):
            value = _number(v, f"rssi_{j}", csv_path, line, empty_ok=False)
            # Stored positive (-dBm): 1..128 dBm below 0 is what the chip can report.
            if not 1 <= value <= 128:
                raise SessionError(f"rssi_{j} {v!r} is not an RSSI (-dBm, 1..128)",
                                   csv_path, line)
            rssi[k, j] = -value
    table = TickTable(
        t_s=_fill_times(t, csv_path),
        node_ids=NODE_IDS,
        rssi_dbm=rssi,
        # The authors' log held each value until the node reported again and
        # kept no arrival times, so the age of a value is unknown.
        age_s=np.full((n, len(NODE_IDS)), np.nan, dtype=np.float32),
        distance_m=distance_cm / 100.0,
        x_m=np.full(n, np.nan),
        y_m=np.full(n, np.nan),
    )
    return table, dt


def read_sankhe2019_csv(csv_path: Path) -> TickTable:
    return _table_from_rows(csv_path, _read_rows(csv_path))[0]


def import_sankhe2019(csv_path: Path | str, out_dir: Path | str, name: str | None = None) -> Path:
    """Convert one of the authors' CSV files into a session directory."""
    csv_path, out_dir = Path(csv_path), Path(out_dir)
    table, dt = _table_from_rows(csv_path, _read_rows(csv_path))
    meta = SessionMeta(
        name=name or csv_path.stem,
        source="import:sankhe2019",
        # From the rows' own intervals: interpolated row times would pull the
        # median towards the mean interval.
        tick_s=_median_row_interval(dt, csv_path),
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
