"""The rows of the session's CSV files (ticks.csv, camera.csv): numbers written with one
fixed format, and read back checked line by line, every bad line a SessionError naming
the file and the line (host.core.session reads and writes the tables themselves)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from host.core.errors import SessionError
from host.core.limits import SESSION_MAX_S, TICK_MAX_S, TICK_MIN_S, TIME_MIN_S

# Fixed formatting keeps CSV output byte-identical for identical data (the
# simulator's same-seed guarantee depends on it).
FLOAT_FORMAT = "{:.4f}"


def format_float(value: float) -> str:
    return "" if math.isnan(value) else FLOAT_FORMAT.format(value)


def parse_float(text: str) -> float:
    return float(text) if text != "" else math.nan


def csv_rows(path: Path, torn_tail_ok: bool = False
              ) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """(header, [(line number, row)]) of a CSV file; SessionError naming the line for
    text that is not UTF-8 or a field over the csv module's limit (128 KiB). With
    `torn_tail_ok`, a last line without its newline (a writer killed mid-row) is dropped."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            lines: Any = f
            if torn_tail_ok:
                lines = f.read().splitlines(keepends=True)
                if lines and not lines[-1].endswith("\n"):
                    lines = lines[:-1]
            reader = csv.reader(lines)
            header = next(reader, None)
            if header is None:
                raise SessionError("empty file (no header)", path)
            rows = [(reader.line_num, row) for row in reader if row]
    except UnicodeDecodeError as exc:
        raise SessionError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", path) from None
    except csv.Error as exc:
        raise SessionError(f"unreadable CSV ({exc})", path, reader.line_num) from None
    return header, rows


# What a numbers-only CSV body written with FLOAT_FORMAT holds; anything else (quotes,
# letters, blank lines, spaces) goes to the row-by-row reader, which says what is wrong.
_PLAIN = frozenset("0123456789.-+,eE\n")


def plain_numbers(path: Path) -> tuple[list[str], np.ndarray, list[int]] | None:
    """(header, rows x columns float64, line number of each row) of a CSV file of plain
    numbers and empty fields (NaN), read by numpy's C parser: the same floats as
    parse_row (both round the decimal text correctly), at a fraction of the time of the
    csv module and a Python float() per field. None when the file holds anything this
    cannot vouch for (other characters, a blank or torn line, a row of another width, an
    infinite value): the row-by-row reader (csv_rows, parse_row) then reads it and names
    what is wrong."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    first, newline, body = text.partition("\n")
    if not newline or not body.endswith("\n") or "\n\n" in body or not _PLAIN.issuperset(body):
        return None
    # empty fields as "nan" (twice: ",,," holds two overlapping pairs)
    body = ("\n" + body).replace(",,", ",nan,").replace(",,", ",nan,")
    body = body.replace("\n,", "\nnan,").replace(",\n", ",nan\n")[1:]
    try:
        data = np.loadtxt(io.StringIO(body), delimiter=",", comments=None, ndmin=2,
                          dtype=np.float64)
    except ValueError:
        return None
    header = next(csv.reader([first]), [])
    if data.shape != (body.count("\n"), len(header)) or np.isinf(data).any():
        return None
    return header, data, list(range(2, len(data) + 2))


def parse_row(path: Path, line: int, row: list[str], width: int) -> list[float]:
    if len(row) != width:
        raise SessionError(f"{len(row)} fields, expected {width}", path, line)
    try:
        values = [parse_float(v) for v in row]
    except ValueError:
        bad = next(v for v in row if not is_float(v))
        raise SessionError(f"{bad[:40]!r} is not a number", path, line) from None
    if any(math.isinf(v) for v in values):
        raise SessionError("an infinite value", path, line)
    return values


def is_float(text: str) -> bool:
    try:
        parse_float(text)
    except ValueError:
        return False
    return True


def check_times(path: Path, t_s: np.ndarray, lines: list[int]) -> None:
    """Row times finite and never decreasing (the authors' data repeats a time once)."""
    bad = np.flatnonzero(~np.isfinite(t_s))
    if len(bad):
        raise SessionError("t_s is empty or not finite", path, lines[bad[0]])
    out = np.flatnonzero((t_s < TIME_MIN_S) | (t_s > SESSION_MAX_S))
    if len(out):  # a time like this would size a tick grid of billions of rows
        raise SessionError(f"t_s {t_s[out[0]]:g} is outside a session's span "
                           f"({TIME_MIN_S:g} to {SESSION_MAX_S:g} s)", path, lines[out[0]])
    back = np.flatnonzero(np.diff(t_s) < 0)
    if len(back):
        k = back[0] + 1
        raise SessionError(f"t_s {t_s[k]:g} is before the previous row's "
                           f"{t_s[k - 1]:g}", path, lines[k])


def check_steps(path: Path, t_s: np.ndarray) -> None:
    """A tick table's rows advance: the median step is a tick (TICK_MIN_S-TICK_MAX_S), so
    no rate or block size derived from it is zero or a division by zero."""
    if len(t_s) < 2:
        return
    step = float(np.median(np.diff(t_s)))
    if not TICK_MIN_S <= step <= TICK_MAX_S:
        raise SessionError(f"t_s: the median step between rows is {step:g} s, not a tick "
                           f"({TICK_MIN_S:g}-{TICK_MAX_S:g} s)", path, 2)


def camera_heading(path: Path, line: int, sources: tuple[str, ...], fields: list[str]
                   ) -> tuple[float, int | None, str]:
    """(heading_deg, marker_id, heading_source) of one row's last three fields, checked:
    heading empty or in [0, 360), marker id empty or a non-negative integer, the source
    one of `sources` and consistent (a heading has a source; a marker heading, a
    marker id)."""
    text, marker_text, source = fields
    try:
        heading = parse_float(text)
    except ValueError:
        raise SessionError(f"heading_deg {text[:40]!r} is not a number", path, line) from None
    if not math.isnan(heading) and not 0.0 <= heading < 360.0:
        raise SessionError(f"heading_deg {heading:g} is not within [0, 360)", path, line)
    marker_id = None
    if marker_text != "":
        if not (marker_text.isascii() and marker_text.isdigit() and len(marker_text) <= 9):
            raise SessionError(f"marker_id {marker_text[:40]!r} is not a non-negative "
                               "integer", path, line)
        marker_id = int(marker_text)
    if source not in sources:
        raise SessionError(f"heading_source {source[:40]!r} is not one of "
                           f"{', '.join(sources)}", path, line)
    if (source == "none") != math.isnan(heading):
        raise SessionError(f"heading_source {source} with heading_deg {text!r}", path, line)
    if source == "marker" and marker_id is None:
        raise SessionError("heading_source marker without a marker_id", path, line)
    return heading, marker_id, source
