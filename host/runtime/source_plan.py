"""What host.infer reads and how fast: one or several coordinators on serial ports, or
a recording replayed (paced at a speed, or as fast as possible), with what the
recording says about itself; and the checks before the first tick that a source can
give the model an estimate at all (pre-flight), so that it is refused in one line
instead of printing "no estimate" forever."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from host.core.session import META_FILE, SessionMeta, read_layout
from host.link.merge import MergedSource
from host.link.replay import ReplaySource
from host.link.serial_port import SerialSource
from host.link.source import LinkError, Source, monotonic_clock
from host.runtime.onnx_model import DistanceModel
from host.runtime.run_source import recording_meta


@dataclass
class SourcePlan:
    """What to read, how fast, and what the recording says about itself (if anything)."""

    source: Source
    paced: bool
    speed: float
    meta: SessionMeta | None  # a recording's session.json, or a port's --layout
    directory: Path | None
    layout_file: Path | None = None  # --layout's file (a port)

    @property
    def meta_file(self) -> Path | None:
        """The file `meta` was read from, for messages."""
        return self.directory / META_FILE if self.directory else self.layout_file

    @property
    def is_port(self) -> bool:
        return not isinstance(self.source, ReplaySource)


def plan_ports(ports: list[str], baud: int, layout: Path | None = None) -> SourcePlan:
    """One coordinator, or several read at once on one clock (links in --port order);
    `layout` (--layout's file) names the room's nodes, as a recording's session.json
    does (a target on link k by its global id, k * 256 + its id on that link)."""
    meta = read_layout(layout) if layout is not None else None
    if len(ports) > 1 and "auto" in ports:
        raise LinkError("--port auto finds one coordinator; name every port when giving "
                        "several")
    clock = monotonic_clock()
    sources = [SerialSource(None if p == "auto" else p, baud=baud, clock=clock)
               for p in ports]
    source: Source = sources[0] if len(sources) == 1 else MergedSource(sources)
    return SourcePlan(source, paced=True, speed=1.0, meta=meta, directory=None,
                      layout_file=layout)


def plan_recording(recording: Path, speed: float) -> SourcePlan:
    """A session directory or raw.bin replayed at `speed` (math.inf: as fast as possible)."""
    if not recording.exists():
        raise LinkError(f"{recording}: no such recording")
    directory, meta = recording_meta(recording)
    source = ReplaySource(recording, speed=speed)
    return SourcePlan(source, paced=not math.isinf(speed), speed=speed, meta=meta,
                      directory=directory)


def check_layout(model: DistanceModel, meta: SessionMeta | None,
                 where: Path | None) -> list[int]:
    """Target ids of the layout (a recording's session.json, a port's --layout, the file
    `where`); refuses one that lacks a reference node the model needs (every estimate
    would be absent)."""
    if meta is None:
        return [model.meta.node_ids[model.meta.target_column]]
    name = where or "the layout"
    missing = [r for r in model.meta.reference_ids if r not in meta.reference_ids]
    if missing:
        raise LinkError(f"{name}: no reference node {', '.join(map(str, missing))} that the "
                        f"model needs (its layout: {model.meta.node_ids}): it could give no "
                        "estimate")
    if not meta.target_ids:
        raise LinkError(f"{name}: no target node")
    return list(meta.target_ids)


def check_stream(model: DistanceModel, source: ReplaySource, targets: list[int]) -> None:
    """A recording must supply every reference the model needs and one of its targets
    with at least one valid reading, or no estimate could ever be made."""
    seen = source.reporting_nodes()
    missing = [r for r in model.meta.reference_ids if r not in seen["reference"]]
    if missing:
        raise LinkError(f"{source.path}: reference node {', '.join(map(str, missing))} "
                        "never sends a valid reading, and the model needs it: no estimate "
                        "could be made")
    if not seen["target"] & set(targets):
        raise LinkError(f"{source.path}: no valid reading from target node(s) "
                        f"{', '.join(map(str, targets))}: no estimate could be made")
