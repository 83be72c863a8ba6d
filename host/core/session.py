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
from typing import Any

import numpy as np

from host.core.errors import WifiDistanceError
from host.core.roles import ROLE_REFERENCE, ROLE_TARGET

SCHEMA_VERSION = 1

META_FILE = "session.json"
TICKS_FILE = "ticks.csv"
CAMERA_FILE = "camera.csv"
RAW_FILE = "raw.bin"

# ROLE_TARGET / ROLE_REFERENCE (imported above) live in host.core.roles; importing them
# from here keeps working.

# Fixed formatting keeps CSV output byte-identical for identical data (the
# simulator's same-seed guarantee depends on it).
_FLOAT_FORMAT = "{:.4f}"


class SessionError(WifiDistanceError, ValueError):
    """A session directory that is missing files or holds malformed data."""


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
    def target_ids(self) -> tuple[int, ...]:
        return tuple(n.node_id for n in self.nodes if n.role == ROLE_TARGET)

    @property
    def reference_ids(self) -> tuple[int, ...]:
        return tuple(n.node_id for n in self.nodes if n.role == ROLE_REFERENCE)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> SessionMeta:
        try:
            version = int(raw.get("schema_version", SCHEMA_VERSION))
            if version > SCHEMA_VERSION:
                raise SessionError(
                    f"session schema {version} is newer than this tool's {SCHEMA_VERSION}"
                )
            return cls(
                name=str(raw["name"]),
                source=str(raw["source"]),
                tick_s=float(raw["tick_s"]),
                wap=Point(**raw["wap"]),
                nodes=[NodeInfo(**n) for n in raw["nodes"]],
                started_utc=str(raw.get("started_utc", "")),
                host=str(raw.get("host", "")),
                camera=dict(raw.get("camera", {})),
                firmware=dict(raw.get("firmware", {})),
                extra=dict(raw.get("extra", {})),
                schema_version=version,
            )
        except (KeyError, TypeError) as exc:
            raise SessionError(f"session.json is missing or mistypes a field: {exc}") from exc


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


@dataclass(frozen=True)
class CameraSample:
    t_s: float
    x_m: float
    y_m: float
    quality: float  # 0 = no trusted detection (a gap), 1 = best


def _fmt(value: float) -> str:
    return "" if math.isnan(value) else _FLOAT_FORMAT.format(value)


def _parse(text: str) -> float:
    return float(text) if text != "" else math.nan


def write_ticks(path: Path, table: TickTable) -> None:
    header = ["t_s"]
    header += [f"rssi_{i}" for i in table.node_ids]
    header += [f"age_{i}" for i in table.node_ids]
    header += ["distance_m", "x_m", "y_m"]
    with open(path, "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(header)
        for k in range(len(table)):
            row = [_fmt(table.t_s[k])]
            row += [_fmt(v) for v in table.rssi_dbm[k]]
            row += [_fmt(v) for v in table.age_s[k]]
            row += [_fmt(table.distance_m[k]), _fmt(table.x_m[k]), _fmt(table.y_m[k])]
            writer.writerow(row)


def read_ticks(path: Path) -> TickTable:
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise SessionError(f"{path}: empty tick table") from None
        rows = [[_parse(v) for v in row] for row in reader if row]
    node_ids = tuple(int(h[5:]) for h in header if h.startswith("rssi_"))
    expected = ["t_s", *(f"rssi_{i}" for i in node_ids), *(f"age_{i}" for i in node_ids),
                "distance_m", "x_m", "y_m"]
    if header != expected:
        raise SessionError(f"{path}: unexpected columns {header}")
    data = np.array(rows, dtype=np.float64).reshape(len(rows), len(header))
    n = len(node_ids)
    return TickTable(
        t_s=data[:, 0].copy(),
        node_ids=node_ids,
        rssi_dbm=data[:, 1 : 1 + n].astype(np.float32),
        age_s=data[:, 1 + n : 1 + 2 * n].astype(np.float32),
        distance_m=data[:, 1 + 2 * n].copy(),
        x_m=data[:, 2 + 2 * n].copy(),
        y_m=data[:, 3 + 2 * n].copy(),
    )


CAMERA_COLUMNS = ("t_s", "x_m", "y_m", "quality")


def _camera_row(s: CameraSample) -> list[str]:
    return [_fmt(s.t_s), _fmt(s.x_m), _fmt(s.y_m), _fmt(s.quality)]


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


def read_camera(path: Path) -> list[CameraSample]:
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header != list(CAMERA_COLUMNS):
            raise SessionError(f"{path}: unexpected camera columns {header}")
        return [CameraSample(*(_parse(v) for v in row)) for row in reader if row]


@dataclass
class Session:
    """A session directory, loaded."""

    path: Path
    meta: SessionMeta
    ticks: TickTable

    @property
    def name(self) -> str:
        return self.meta.name


def write_meta(directory: Path, meta: SessionMeta) -> None:
    """session.json by write-and-rename: a reader (or a crash) sees the old file or the
    new one, never half of one."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    text = meta.to_json()
    temporary = directory / f".{META_FILE}.tmp"
    try:
        with open(temporary, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(temporary, directory / META_FILE)
    finally:
        temporary.unlink(missing_ok=True)  # only still there if the rename did not happen


def read_meta(directory: Path) -> SessionMeta:
    path = Path(directory) / META_FILE
    if not path.is_file():
        raise SessionError(f"{directory}: not a session (no {META_FILE})")
    try:
        return SessionMeta.from_dict(json.loads(path.read_text()))
    except json.JSONDecodeError as exc:
        raise SessionError(f"{path}: not valid JSON ({exc})") from exc


def load_session(directory: Path | str) -> Session:
    directory = Path(directory)
    meta = read_meta(directory)
    ticks_path = directory / TICKS_FILE
    if not ticks_path.is_file():
        raise SessionError(f"{directory}: no {TICKS_FILE} (run `python -m host.collect "
                           f"rebuild {directory}` to derive it from the raw records)")
    return Session(path=directory, meta=meta, ticks=read_ticks(ticks_path))


def find_sessions(root: Path | str) -> list[Path]:
    """A session directory itself, or every session directory below `root`, sorted."""
    root = Path(root)
    if (root / META_FILE).is_file():
        return [root]
    found = sorted(p.parent for p in root.rglob(META_FILE))
    if not found:
        raise SessionError(f"{root}: no session directories (no {META_FILE} found)")
    return found
