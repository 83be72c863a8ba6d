"""Importer for the recordings the paper's authors released (their `sorted_data`), and
the dispatch to their raw logs' importer (host.core.sankhe2019_raw) by the header.

Their sorted files hold one row per camera frame: the target's distance to the
WAP in cm and the latest RSSI of each of the five nodes as a positive number
(−dBm). Each row becomes one row of our tick table, unchanged apart from units,
so that nothing the authors recorded is lost or smoothed here (the median
filter on distance belongs to training).

The `T` and `dt` columns are not these rows' times: the authors' sorting script
dropped corrupt rows and then assigned `dt` and `T` by index, so row i carries
the time of original row i (data set README). Rows are therefore spaced at one
stated interval, by default the file's true mean kept-row step measured on the
authors' raw logs (MEAN_ROW_STEP_S), and the session is marked as having
approximate times: a span is right, a lag or speed over a stretch of it only
roughly.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from host.core.sankhe2019_raw import (
    NODE_IDS,
    ROUTER_CM,
    RawImport,
    import_raw,
    is_raw_header,
    number_field,
)
from host.core.session import (
    APPROXIMATE_TIMES,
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

# The authors' layout in their camera frame (data set README), in metres.
WAP = Point(ROUTER_CM[0] / 100.0, ROUTER_CM[1] / 100.0)  # the router, as the raw logs place it
REFERENCE_POSITIONS = {1: (2.28, -1.476), 2: (2.28, 1.376), 3: (-1.868, -1.476),
                       4: (-1.868, 1.376)}
EXPECTED_COLUMNS = ["", "distance", "dt", "T", *(f"rssi_{i}" for i in NODE_IDS)]
# The true mean step between kept rows, from the authors' raw logs (their spans over
# rows - 1: 836.7 s, 2 127.4 s, 18 011 s), per released file and its row count.
MEAN_ROW_STEP_S = {("31-05_2_sorted.csv", 3796): 0.220, ("31-05_3_sorted.csv", 9853): 0.216,
                   ("pos1_sorted.csv", 14070): 1.28}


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


def estimated_row_step_s(dt: np.ndarray) -> float:
    """A file we have no raw log for: the mean logged step of the original rows (the
    `dt` present) divided by the share of rows that carry one (the kept share), i.e.
    the original rows' mean step stretched by the rows dropped. Within about 20 % of
    the truth on the three released files (0.201, 0.175, 1.19 s against 0.220, 0.216,
    1.28 s), which is why those three use their measured steps instead."""
    known = dt[np.isfinite(dt) & (dt > 0)]
    if not len(known):
        return float("nan")
    return float(np.mean(known) / (len(known) / len(dt)))


def row_step_s(csv_path: Path, rows: int, dt: np.ndarray,
               row_interval_s: float | None) -> tuple[float, str]:
    """(seconds between rows, where that figure comes from)."""
    if row_interval_s is not None:
        if not (math.isfinite(row_interval_s) and row_interval_s > 0):
            raise SessionError(f"row interval {row_interval_s!r} s is not a positive number",
                               csv_path)
        return float(row_interval_s), "given (--row-interval)"
    known = MEAN_ROW_STEP_S.get((csv_path.name, rows))
    if known is not None:
        return known, "the mean kept-row step measured on the authors' raw log"
    step = estimated_row_step_s(dt)
    if not (math.isfinite(step) and step > 0):
        raise SessionError("no positive dt to estimate the row interval from: give it "
                           "(--row-interval S)", csv_path)
    return round(step, 4), "estimated: mean dt / share of rows with a dt"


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
    distance_cm, dt = np.empty(n), np.empty(n)
    rssi = np.empty((n, len(NODE_IDS)), dtype=np.float32)
    for k, (line, r) in enumerate(rows):
        if len(r) != len(EXPECTED_COLUMNS):
            raise SessionError(f"{len(r)} fields, expected {len(EXPECTED_COLUMNS)}",
                               csv_path, line)
        distance_cm[k] = number_field(r[1], "distance", csv_path, line, empty_ok=False)
        if distance_cm[k] < 0:
            raise SessionError(f"distance {r[1]!r} is negative", csv_path, line)
        dt[k] = number_field(r[2], "dt", csv_path, line, empty_ok=True)
        number_field(r[3], "T", csv_path, line, empty_ok=True)  # checked; not these rows' time
        for j, v in enumerate(r[4:9]):
            value = number_field(v, f"rssi_{j}", csv_path, line, empty_ok=False)
            # Stored positive (-dBm): 1..128 dBm below 0 is what the chip can report.
            if not 1 <= value <= 128:
                raise SessionError(f"rssi_{j} {v!r} is not an RSSI (-dBm, 1..128)",
                                   csv_path, line)
            rssi[k, j] = -value
    table = TickTable(
        t_s=np.arange(n, dtype=np.float64),  # row index: import_sankhe2019 spaces the rows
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


def read_sankhe2019_csv(csv_path: Path, row_interval_s: float | None = None) -> TickTable:
    """A sorted file's tick table, rows spaced at `row_interval_s` (None: row_step_s's
    default)."""
    table, dt = _table_from_rows(csv_path, _read_rows(csv_path))
    step, _ = row_step_s(csv_path, len(table), dt, row_interval_s)
    table.t_s = table.t_s * step
    return table


def _file_header(csv_path: Path) -> list[str] | None:
    try:
        with open(csv_path, newline="", encoding="utf-8") as f:
            return next(csv.reader(f), None)
    except (UnicodeDecodeError, csv.Error):
        return None  # _read_rows names what is wrong
    except OSError as exc:
        raise SessionError(f"cannot read ({exc.strerror})", csv_path) from None


def import_sankhe2019(csv_path: Path | str, out_dir: Path | str, name: str | None = None,
                      row_interval_s: float | None = None) -> Path:
    """Convert one of the authors' sorted CSV files into a session directory."""
    csv_path, out_dir = Path(csv_path), Path(out_dir)
    table, dt = _table_from_rows(csv_path, _read_rows(csv_path))
    step, step_source = row_step_s(csv_path, len(table), dt, row_interval_s)
    table.t_s = table.t_s * step
    meta = SessionMeta(
        name=name or csv_path.stem,
        source="import:sankhe2019",
        # The rows' nominal (median) interval, from the authors' dt: what per-row
        # figures (changes per row) refer to; the rows' times use the mean step.
        tick_s=_median_row_interval(dt, csv_path),
        wap=WAP,
        nodes=layout_nodes(),
        camera={"source": "authors' ceiling camera", "filtered": False},
        extra={"source_file": csv_path.name, "rows": len(table),
               "distance": "unfiltered camera distance (the authors median-filtered it, "
                           "kernel 11, before training)",
               "age": "unknown: values are held until the node reports again",
               APPROXIMATE_TIMES: True, "row_interval_s": step,
               "row_interval_source": step_source,
               "times": "rows spaced evenly at row_interval_s: the file's T and dt are not "
                        "these rows' times (data set README), so a span is right and a lag "
                        "or speed over part of it only roughly"},
    )
    write_meta(out_dir, meta)
    write_ticks(out_dir / TICKS_FILE, table)
    return out_dir


def import_any(csv_path: Path | str, out_dir: Path | str, name: str | None = None,
               row_interval_s: float | None = None,
               router_cm: tuple[float, float] = ROUTER_CM) -> RawImport | Path:
    """A sorted file (-> its session directory) or a raw log (-> RawImport), by header."""
    csv_path, out_dir = Path(csv_path), Path(out_dir)
    if is_raw_header(_file_header(csv_path)):
        return import_raw(csv_path, out_dir, name, router_cm, layout_nodes())
    return import_sankhe2019(csv_path, out_dir, name, row_interval_s)
