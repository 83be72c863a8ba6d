"""A session on disk: its metadata, its camera track and its derived tick table.

Every tool reads sessions through this module, whether `host.collect` recorded
them, `host.sim` generated them or an importer converted someone else's data,
so they are all the same to training and inference. The layout is specified in
docs/recording.md; the raw serial log (raw.bin) has its own module,
`host.link.rawlog`.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np

from host.core.csv_rows import (
    check_steps,
    check_times,
    csv_rows,
    format_float,
    parse_row,
    plain_numbers,
)
from host.core.errors import SessionError, read_json_file
from host.core.limits import GAP_S, TICK_MAX_S, TICK_MIN_S
from host.core.roles import ROLE_REFERENCE, ROLE_TARGET

SCHEMA_VERSION = 1

META_FILE = "session.json"
TICKS_FILE = "ticks.csv"
CAMERA_FILE = "camera.csv"
RAW_FILE = "raw.bin"
APPROXIMATE_TIMES = "approximate_times"  # SessionMeta.extra key, see approximate_times

# ROLE_TARGET / ROLE_REFERENCE (imported above) live in host.core.roles; importing them
# from here keeps working.

ROLES = (ROLE_TARGET, ROLE_REFERENCE)

# RSSI a file may hold, dBm: the wire's int8 range below 0. 0 and above (+31 is the
# ESP8266's failure value) and anything not finite are not readings.
FILE_RSSI_MIN_DBM = -128.0
FILE_RSSI_MAX_DBM = -1.0

@dataclass(frozen=True)
class Point:
    x_m: float
    y_m: float


@dataclass(frozen=True)
class NodeInfo:
    """One ESP8266 node: its id on the wire, its role and where it stands."""

    node_id: int
    role: str  # ROLE_TARGET or ROLE_REFERENCE
    x_m: float | None = None  # None for a target (it moves)
    y_m: float | None = None
    mac: str | None = None


@dataclass
class SessionMeta:
    """Everything about a session that is not a time series (session.json)."""

    name: str
    source: str  # "collect", "sim", "import:sankhe2019", ...
    tick_s: float  # nominal interval of the tick table's rows
    wap: Point
    nodes: list[NodeInfo]
    started_utc: str = ""
    host: str = ""
    camera: dict[str, Any] = field(default_factory=dict)  # calibration, fps, ...
    firmware: dict[str, Any] = field(default_factory=dict)  # from the HELLO frame
    extra: dict[str, Any] = field(default_factory=dict)  # source-specific facts
    schema_version: int = SCHEMA_VERSION

    @property
    def node_ids(self) -> tuple[int, ...]:
        return tuple(n.node_id for n in self.nodes)

    @property
    def approximate_times(self) -> bool:
        """Row times not measured but assigned (extra[APPROXIMATE_TIMES]): anything in
        seconds computed on the session is approximate."""
        return bool(self.extra.get(APPROXIMATE_TIMES, False))

    @property
    def target_ids(self) -> tuple[int, ...]:
        return tuple(n.node_id for n in self.nodes if n.role == ROLE_TARGET)

    @property
    def reference_ids(self) -> tuple[int, ...]:
        return tuple(n.node_id for n in self.nodes if n.role == ROLE_REFERENCE)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_dict(cls, raw: Any, path: Path | str | None = None) -> SessionMeta:
        """Checked for type, range and finiteness; SessionError naming `path` otherwise."""
        def fail(message: str) -> SessionError:
            return SessionError(message, path)

        if not isinstance(raw, dict):
            raise fail(f"holds a JSON {type(raw).__name__}, expected an object")
        missing = [k for k in ("name", "source", "tick_s", "wap", "nodes") if k not in raw]
        if missing:
            raise fail(f"missing field(s) {', '.join(missing)}")
        version = raw.get("schema_version", SCHEMA_VERSION)
        if not _is_int(version) or version < 1:
            raise fail(f"schema_version {version!r} is not a positive integer")
        if version > SCHEMA_VERSION:
            raise fail(f"session schema {version} is newer than this tool's {SCHEMA_VERSION}")
        tick_s = raw["tick_s"]
        if not _is_number(tick_s) or not TICK_MIN_S <= tick_s <= TICK_MAX_S:  # NaN too
            raise fail(f"tick_s {tick_s!r} is not a number of seconds in "
                       f"{TICK_MIN_S:g}-{TICK_MAX_S:g}")
        for key in ("name", "source", "started_utc", "host"):
            if key in raw and not isinstance(raw[key], str):
                raise fail(f"{key} {raw[key]!r} is not a string")
        for key in ("camera", "firmware", "extra"):
            if key in raw and not isinstance(raw[key], dict):
                raise fail(f"{key} is a {type(raw[key]).__name__}, expected an object")
        return cls(
            name=raw["name"], source=raw["source"], tick_s=float(tick_s),
            wap=_point(raw["wap"], "wap", fail), nodes=_nodes(raw["nodes"], fail),
            started_utc=raw.get("started_utc", ""), host=raw.get("host", ""),
            camera=dict(raw.get("camera", {})), firmware=dict(raw.get("firmware", {})),
            extra=dict(raw.get("extra", {})), schema_version=version)


def _is_int(value: Any) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _point(raw: Any, what: str, fail: Any) -> Point:
    if not isinstance(raw, dict) or set(raw) != {"x_m", "y_m"} or not all(
            _is_number(v) and math.isfinite(v) for v in raw.values()):
        raise fail(f"{what} {raw!r} is not {{\"x_m\": number, \"y_m\": number}}")
    return Point(float(raw["x_m"]), float(raw["y_m"]))


def _nodes(raw: Any, fail: Any) -> list[NodeInfo]:
    if not isinstance(raw, list) or not raw:
        raise fail("nodes is not a non-empty list")
    nodes, seen = [], set()
    allowed = {"node_id", "role", "x_m", "y_m", "mac"}
    for k, n in enumerate(raw):
        if not isinstance(n, dict):
            raise fail(f"nodes[{k}] is not an object")
        extra = sorted(set(n) - allowed)
        if extra:
            raise fail(f"nodes[{k}] has unknown field(s) {', '.join(extra)}")
        node_id, role = n.get("node_id"), n.get("role")
        if not _is_int(node_id) or node_id < 0:
            raise fail(f"nodes[{k}].node_id {node_id!r} is not a non-negative integer")
        if node_id in seen:
            raise fail(f"node id {node_id} is listed twice")
        seen.add(node_id)
        if role not in ROLES:
            raise fail(f"node {node_id}: unknown role {role!r} (expected one of "
                       f"{', '.join(ROLES)})")
        for key in ("x_m", "y_m"):
            value = n.get(key)
            if value is not None and not (_is_number(value) and math.isfinite(value)):
                raise fail(f"node {node_id}: {key} {value!r} is not a finite number")
        mac = n.get("mac")
        if mac is not None and not isinstance(mac, str):
            raise fail(f"node {node_id}: mac {mac!r} is not a string")
        nodes.append(NodeInfo(node_id=node_id, role=role, x_m=n.get("x_m"), y_m=n.get("y_m"),
                              mac=mac))
    return nodes


@dataclass
class TickTable:
    """The derived, regular time series that models train on (ticks.csv).

    One row per tick. `rssi_dbm[:, j]` is the latest RSSI (dBm, negative) that
    node `node_ids[j]` reported at or before the tick, NaN before its first
    report; `age_s[:, j]` is how old that reading was at the tick. `distance_m`
    is the camera's target-to-WAP distance, NaN where the camera had no trusted
    detection. For sessions with several targets, `distance_m`/`x_m`/`y_m`
    belong to `truth_target` (see SessionMeta.extra).
    """

    t_s: np.ndarray  # (T,) float64, seconds since session start
    node_ids: tuple[int, ...]
    rssi_dbm: np.ndarray  # (T, N) float32
    age_s: np.ndarray  # (T, N) float32
    distance_m: np.ndarray  # (T,) float64
    x_m: np.ndarray  # (T,) float64
    y_m: np.ndarray  # (T,) float64

    def __post_init__(self) -> None:
        n_ticks, n_nodes = len(self.t_s), len(self.node_ids)
        for name in ("rssi_dbm", "age_s"):
            if getattr(self, name).shape != (n_ticks, n_nodes):
                raise SessionError(f"{name} has shape {getattr(self, name).shape}, "
                                   f"expected {(n_ticks, n_nodes)}")
        for name in ("distance_m", "x_m", "y_m"):
            if getattr(self, name).shape != (n_ticks,):
                raise SessionError(f"{name} has {len(getattr(self, name))} rows, "
                                   f"expected {n_ticks}")

    def __len__(self) -> int:
        return len(self.t_s)

    def column(self, node_id: int) -> int:
        """Index of a node's column in rssi_dbm / age_s."""
        try:
            return self.node_ids.index(node_id)
        except ValueError:
            raise SessionError(f"node {node_id} is not in this tick table "
                               f"(nodes {list(self.node_ids)})") from None


def write_ticks(path: Path, table: TickTable) -> None:
    """ticks.csv written beside (`.ticks.csv.tmp`), synced and renamed over the old one:
    a full disk or a crash leaves the old file whole, never half of the new one."""
    path = Path(path)
    header = ["t_s"]
    header += [f"rssi_{i}" for i in table.node_ids]
    header += [f"age_{i}" for i in table.node_ids]
    header += ["distance_m", "x_m", "y_m"]
    temporary = path.with_name(f".{path.name}.tmp")
    try:
        with open(temporary, "w", newline="") as f:
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(header)
            for k in range(len(table)):
                row = [format_float(table.t_s[k])]
                row += [format_float(v) for v in table.rssi_dbm[k]]
                row += [format_float(v) for v in table.age_s[k]]
                row += [format_float(v) for v in (table.distance_m[k], table.x_m[k],
                                                  table.y_m[k])]
                writer.writerow(row)
            f.flush()
            os.fsync(f.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)  # only still there if the rename did not happen


def count_rows(path: Path) -> int:
    """Data rows of a CSV file (lines after the header); 0 when there is no file."""
    try:
        with open(path, "rb") as f:
            return max(0, sum(1 for _ in f) - 1)
    except FileNotFoundError:
        return 0


# Sources whose ticks.csv is derived on the tick grid (host.collect rebuild, host.sim):
# every row one tick after the one before, or after a gap of more than GAP_S.
GRID_SOURCES = ("collect", "sim")
GRID_TOLERANCE = 0.01  # of a tick: the CSV's rounding, never a second rate


def read_ticks(path: Path, grid_tick_s: float | None = None) -> TickTable:
    """ticks.csv, checked: the documented columns, numbers, finite ordered t_s, RSSI
    (dBm) empty or within FILE_RSSI_MIN_DBM..FILE_RSSI_MAX_DBM, ages not negative;
    with `grid_tick_s`, rows one tick apart (or a gap: GAP_S)."""
    path = Path(path)
    fast = plain_numbers(path)
    header, rows = (fast[0], []) if fast is not None else csv_rows(path)
    node_ids = []
    for h in header:
        if h.startswith("rssi_"):
            try:
                node_ids.append(int(h[5:]))
            except ValueError:
                raise SessionError(f"column {h[:40]!r} does not name a node id", path,
                                   1) from None
    node_ids_t = tuple(node_ids)
    expected = ["t_s", *(f"rssi_{i}" for i in node_ids_t),
                *(f"age_{i}" for i in node_ids_t), "distance_m", "x_m", "y_m"]
    if header != expected or len(set(node_ids_t)) != len(node_ids_t):
        raise SessionError(f"unexpected columns {header[:12]}", path, 1)
    if fast is not None:
        _, data, lines = fast
    else:
        lines = [line for line, _ in rows]
        data = np.array([parse_row(path, line, row, len(header)) for line, row in rows],
                        dtype=np.float64).reshape(len(rows), len(header))
    n = len(node_ids_t)
    check_times(path, data[:, 0], lines)
    check_steps(path, data[:, 0])
    if grid_tick_s is not None:
        _check_grid(path, data[:, 0], lines, grid_tick_s)
    rssi = data[:, 1 : 1 + n]
    with np.errstate(invalid="ignore"):
        out = ~np.isnan(rssi) & ((rssi < FILE_RSSI_MIN_DBM) | (rssi > FILE_RSSI_MAX_DBM))
        neg_age = data[:, 1 + n : 1 + 2 * n] < 0
    if out.any():
        k, j = np.argwhere(out)[0]
        value = rssi[k, j]
        what = ("the ESP8266's failure value, not a reading" if value == 31 else
                f"outside {FILE_RSSI_MIN_DBM:g}..{FILE_RSSI_MAX_DBM:g} dBm")
        raise SessionError(f"rssi_{node_ids_t[j]} = {value:g} is {what}", path, lines[k])
    if neg_age.any():
        k, j = np.argwhere(neg_age)[0]
        raise SessionError(f"age_{node_ids_t[j]} is negative", path, lines[k])
    with np.errstate(invalid="ignore"):
        not_distance = np.flatnonzero(data[:, 1 + 2 * n] <= 0)  # NaN (no truth) passes
    if len(not_distance):
        k = not_distance[0]
        raise SessionError(f"distance_m {data[k, 1 + 2 * n]:g} is not a distance (a target "
                           "is more than 0 m from the WAP)", path, lines[k])
    return TickTable(
        t_s=data[:, 0].copy(),
        node_ids=node_ids_t,
        rssi_dbm=rssi.astype(np.float32),
        age_s=data[:, 1 + n : 1 + 2 * n].astype(np.float32),
        distance_m=data[:, 1 + 2 * n].copy(),
        x_m=data[:, 2 + 2 * n].copy(),
        y_m=data[:, 3 + 2 * n].copy(),
    )


def _check_grid(path: Path, t_s: np.ndarray, lines: list[int], tick_s: float) -> None:
    """Rows of a grid source one tick apart: another step (the rows of two rates mixed,
    rows dropped or added by hand) would make every window span the wrong time."""
    steps = np.diff(t_s)
    off = np.flatnonzero((np.abs(steps - tick_s) > GRID_TOLERANCE * tick_s) &
                         (steps <= GAP_S))
    if len(off):
        k = int(off[0])
        raise SessionError(f"t_s steps {steps[k]:.6g} s from the row before, not one tick "
                           f"({tick_s:g} s, session.json) nor a gap of more than "
                           f"{GAP_S:g} s ({len(off)} such rows): rows of this source are "
                           "one tick apart", path, lines[k + 1])


@dataclass
class Session:
    """A session directory, loaded."""

    path: Path
    meta: SessionMeta
    ticks: TickTable

    @property
    def name(self) -> str:
        return self.meta.name


def write_meta(directory: Path, meta: SessionMeta, reserve: int = 0) -> None:
    """session.json by write-and-rename: a reader (or a crash) sees the old file or the
    new one, never half of one. `reserve` bytes of trailing spaces (JSON whitespace) keep
    room for `rewrite_meta_in_place` when the disk is full."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    text = meta.to_json() + " " * reserve
    temporary = directory / f".{META_FILE}.tmp"
    try:
        with open(temporary, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(temporary, directory / META_FILE)
    finally:
        temporary.unlink(missing_ok=True)  # only still there if the rename did not happen


def rewrite_meta_in_place(directory: Path, meta: SessionMeta) -> bool:
    """session.json overwritten in the blocks it already has (a full disk has no room for
    a new file): True if the new text fit in the old file's size, padded with spaces."""
    path = Path(directory) / META_FILE
    text = meta.to_json().encode()
    try:
        size = path.stat().st_size
        if len(text) > size:
            return False
        with open(path, "r+b") as f:
            f.write(text + b" " * (size - len(text)))
            f.flush()
            os.fsync(f.fileno())
    except OSError:
        return False
    return True


def read_meta(directory: Path) -> SessionMeta:
    path = Path(directory) / META_FILE
    if not path.is_file():
        raise SessionError(f"{directory}: not a session (no {META_FILE})")
    return SessionMeta.from_dict(read_json_file(path, SessionError), path)


def read_layout(path: Path | str) -> SessionMeta:
    """A layout file: a JSON object with session.json's `wap` and `nodes` (a session.json
    will do; its other fields are not read), checked as session.json's are (finite
    positions, unique ids, known roles). SessionError naming the file otherwise."""
    path = Path(path)
    try:
        raw = read_json_file(path, SessionError)
    except OSError as exc:
        raise SessionError(f"unreadable ({exc.strerror or exc})", path) from None
    if not isinstance(raw, dict):
        raise SessionError(f"holds a JSON {type(raw).__name__}, expected an object with "
                           "`wap` and `nodes`", path)
    # tick_s is session.json's and checked there; a layout has none, so any valid one
    return SessionMeta.from_dict({"name": path.stem, "source": "layout",
                                  "tick_s": TICK_MIN_S, "wap": raw.get("wap"),
                                  "nodes": raw.get("nodes")}, path)


def load_session(directory: Path | str) -> Session:
    directory = Path(directory)
    meta = read_meta(directory)
    ticks_path = directory / TICKS_FILE
    if not ticks_path.is_file():
        raise SessionError(f"{directory}: no {TICKS_FILE} (run `python -m host.collect "
                           f"rebuild {directory}` to derive it from the raw records)")
    grid = meta.tick_s if meta.source in GRID_SOURCES else None
    return Session(path=directory, meta=meta, ticks=read_ticks(ticks_path, grid))


def find_sessions(root: Path | str) -> list[Path]:
    """A session directory itself, or every session directory below `root`, sorted."""
    root = Path(root)
    if (root / META_FILE).is_file():
        return [root]
    found = sorted(p.parent for p in root.rglob(META_FILE))
    if not found:
        raise SessionError(f"{root}: no session directories (no {META_FILE} found)")
    return found
