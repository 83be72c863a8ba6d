"""Everything derived in a session, re-derived from what was recorded raw.

raw.bin is decoded exactly as the live recorder decoded it (the same
`StreamDecoder`, chunk by chunk, with the port events in place), the
coordinator's millisecond stamps are mapped to session time by the robust
clock fit, and the tick table is assembled from those aligned times and the
camera track.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from host.core.camera_file import CameraSample, read_camera
from host.core.session import (
    CAMERA_FILE,
    RAW_FILE,
    TICKS_FILE,
    NodeInfo,
    SessionError,
    SessionMeta,
    TickTable,
    count_rows,
    read_meta,
    write_meta,
    write_ticks,
)
from host.link.clock import ClockFit, fit_clock
from host.link.protocol import DecoderStats, Hello, Reading, Status
from host.link.rawlog import KIND_EVENT, KIND_SERIAL, Skip, read_raw_log
from host.link.source import Chunk, LinkEvent, StreamDecoder
from host.link.ticks import Arena, TimedReading, derive_ticks


@dataclass
class DecodedRecording:
    """What a raw.bin holds, decoded; times are host receive times."""

    readings: list[tuple[float, Reading]] = field(default_factory=list)
    hellos: list[tuple[float, Hello]] = field(default_factory=list)
    statuses: list[tuple[float, Status]] = field(default_factory=list)
    events: list[LinkEvent] = field(default_factory=list)
    stats: DecoderStats = field(default_factory=DecoderStats)
    ignored_trailing_bytes: int = 0
    serial_bytes: int = 0
    duration_s: float = 0.0
    skips: list[Skip] = field(default_factory=list)  # damaged stretches of raw.bin
    time_repairs: list[str] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)  # the reader's lines about both


def decode_raw(path: Path | str) -> DecodedRecording:
    contents = read_raw_log(path)
    decoder = StreamDecoder()
    out = DecodedRecording(ignored_trailing_bytes=contents.ignored_trailing_bytes,
                           skips=contents.skips, time_repairs=contents.time_repairs,
                           damage=contents.damage_lines())
    for rec in contents.records:
        if rec.kind == KIND_SERIAL:
            item: Chunk | LinkEvent = Chunk(rec.t_s, rec.payload)
            out.serial_bytes += len(rec.payload)
        elif rec.kind == KIND_EVENT:
            ev = dict(rec.event)
            item = LinkEvent(rec.t_s, str(ev.pop("event", "unknown")), ev)
            out.events.append(item)
        else:  # the reader lists unknown kinds as skips; none reach here
            continue
        for t_s, msg in decoder.feed(item):
            if isinstance(msg, Reading):
                out.readings.append((t_s, msg))
            elif isinstance(msg, Hello):
                out.hellos.append((t_s, msg))
            elif isinstance(msg, Status):
                out.statuses.append((t_s, msg))
    out.stats = decoder.stats
    if contents.records:
        out.duration_s = contents.records[-1].t_s - contents.records[0].t_s
    return out


def align_readings(readings: list[tuple[float, Reading]]) -> tuple[list[TimedReading],
                                                                   ClockFit | None]:
    """Valid readings on session time via the clock fit (invalid RSSI is dropped:
    a node that is not associated or whose read failed has no measurement)."""
    if not readings:
        return [], None
    coord_ms = np.array([r.coord_ms for _, r in readings], dtype=np.float64)
    host_t = np.array([t for t, _ in readings], dtype=np.float64)
    fit = fit_clock(coord_ms, host_t)
    aligned = fit.aligned()
    timed = [TimedReading(float(t), r.node_id, float(r.rssi_dbm))
             for t, (_, r) in zip(aligned, readings, strict=True) if r.valid]
    return timed, fit


def read_camera_track(path: Path) -> list[CameraSample]:
    """camera.csv as host.core.camera_file.read_camera reads it (checked, errors naming the
    line), but tolerating a torn last row (the recorder killed mid-write): that row is
    dropped, the rest kept."""
    return read_camera(path, torn_tail_ok=True)


def hello_fields(hello: Hello) -> dict[str, Any]:
    return {"fw_version": hello.fw_version, "protocol_version": hello.protocol_version,
            "channel": hello.channel, "mac": hello.mac, "baud": hello.baud}


@dataclass
class RebuildReport:
    ticks: int
    readings: int
    valid_readings: int
    camera_samples: int
    clock_segments: int
    camera_headings: int  # of the camera_samples, those with a heading
    median_delay_ms: float | None
    ignored_trailing_bytes: int
    damaged_records: int = 0  # stretches of raw.bin skipped as damaged
    skipped_bytes: int = 0
    damage: list[str] = field(default_factory=list)  # where, one line per kind of damage
    camera_outside_arena: int = 0  # trusted fixes outside the arena (+ margin): not truth


def _add_unlisted_nodes(meta: SessionMeta, decoded: DecodedRecording) -> bool:
    """Nodes that reported but are not in session.json join it (e.g. extra targets,
    ids 5+, on a default layout), so their readings reach ticks.csv. True if any did."""
    listed = set(meta.node_ids)
    seen: dict[int, str] = {}
    for _, r in decoded.readings:
        if r.node_id not in listed:
            seen.setdefault(r.node_id, r.role)
    for node_id, role in sorted(seen.items()):
        meta.nodes.append(NodeInfo(node_id=node_id, role=role))
    if seen:
        meta.extra["nodes_added_from_stream"] = sorted(seen)
    return bool(seen)


def derive_session_ticks(meta: SessionMeta, decoded: DecodedRecording,
                         camera: list[CameraSample]) -> tuple[TickTable, ClockFit | None,
                                                              list[TimedReading]]:
    timed, fit = align_readings(decoded.readings)
    if not timed and not camera:
        raise SessionError("no valid readings and no camera samples: nothing to derive")
    times = [r.t_s for r in timed] + [s.t_s for s in camera]
    # Ticks start at the session's start at the earliest (aligned reading times can
    # sit a millisecond before the first chunk's arrival).
    table = derive_ticks(timed, camera, meta.node_ids, meta.wap, tick_s=meta.tick_s,
                         start_s=max(0.0, min(times)), end_s=max(times),
                         arena=Arena.of(meta.wap, meta.nodes))
    return table, fit, timed


def rebuild_session(directory: Path | str) -> RebuildReport:
    """Re-derive ticks.csv (and HELLO fields in session.json) from raw.bin + camera.csv."""
    directory = Path(directory)
    meta = read_meta(directory)
    raw_path = directory / RAW_FILE
    if not raw_path.is_file():
        raise SessionError(f"{directory}: no {RAW_FILE} to rebuild from")
    decoded = decode_raw(raw_path)
    meta_changed = _add_unlisted_nodes(meta, decoded)
    camera_path = directory / CAMERA_FILE
    camera = read_camera_track(camera_path) if camera_path.is_file() else []
    table, fit, timed = derive_session_ticks(meta, decoded, camera)
    had = count_rows(directory / TICKS_FILE)
    if had and not len(table):
        raise SessionError(f"{directory / TICKS_FILE}: rebuild derived 0 ticks (tick_s "
                           f"{meta.tick_s:g} s) and would replace its {had} rows; left as "
                           "it was")
    write_ticks(directory / TICKS_FILE, table)
    if decoded.hellos and not meta.firmware:
        meta.firmware = hello_fields(decoded.hellos[0][1])
        meta_changed = True
    if meta_changed:
        write_meta(directory, meta)
    delays = [s.median_delay_s for s in fit.segments if s.fitted] if fit else []
    return RebuildReport(
        ticks=len(table), readings=len(decoded.readings), valid_readings=len(timed),
        camera_samples=sum(1 for s in camera if s.quality > 0),
        camera_outside_arena=Arena.of(meta.wap, meta.nodes).outside(camera),
        camera_headings=sum(1 for s in camera if s.quality > 0 and s.heading_source != "none"),
        clock_segments=len(fit.segments) if fit else 0,
        median_delay_ms=round(1000 * float(np.median(delays)), 2) if delays else None,
        ignored_trailing_bytes=decoded.ignored_trailing_bytes,
        damaged_records=len(decoded.skips),
        skipped_bytes=sum(s.length for s in decoded.skips), damage=decoded.damage)


def report_json(report: RebuildReport) -> str:
    return json.dumps(report.__dict__, sort_keys=True)
