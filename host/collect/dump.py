"""`python -m host.collect dump FILE`: what a raw.bin holds, message by message or summed up."""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any, TextIO

from host.collect.rebuild import decode_raw, read_camera_track
from host.core.camera_file import HEADING_SOURCES
from host.core.session import CAMERA_FILE, RAW_FILE
from host.link.protocol import Heading, Health, Hello, Reading, Status
from host.link.rawlog import KIND_EVENT, KIND_SERIAL, read_raw_log
from host.link.source import Chunk, LinkEvent, StreamDecoder


def raw_path(path: Path | str) -> Path:
    """A raw.bin itself, or the raw.bin of a session directory."""
    path = Path(path)
    return path / RAW_FILE if path.is_dir() else path


def camera_summary(path: Path) -> dict[str, Any] | None:
    """Counts of a camera.csv: frames, trusted fixes, how many of those have a heading
    and from where, which markers were seen (None without the file)."""
    if not path.is_file():
        return None
    samples = read_camera_track(path)
    trusted = [s for s in samples if s.quality > 0]
    sources = {k: sum(1 for s in trusted if s.heading_source == k) for k in HEADING_SOURCES}
    markers: dict[str, int] = {}
    for s in trusted:
        if s.marker_id is not None:
            markers[str(s.marker_id)] = markers.get(str(s.marker_id), 0) + 1
    with_heading = len(trusted) - sources["none"]
    return {"file": str(path), "frames": len(samples), "trusted": len(trusted),
            "with_heading": with_heading,
            "heading_coverage": round(with_heading / len(trusted), 4) if trusted else None,
            "heading_sources": sources, "markers": dict(sorted(markers.items()))}


def summary(path: Path | str) -> dict[str, Any]:
    """raw.bin's counts, and camera.csv's (`camera_summary`) when the session has one."""
    decoded = decode_raw(raw_path(path))
    st = decoded.stats
    duration = decoded.duration_s
    per_node = {str(k): v for k, v in sorted(st.readings_per_node.items())}
    rates = {k: round(v / duration, 2) if duration > 0 else None for k, v in per_node.items()}
    return {
        "file": str(raw_path(path)),
        "duration_s": round(duration, 3),
        "serial_bytes": decoded.serial_bytes,
        "frames_ok": st.frames_ok,
        "per_type": dict(sorted(st.per_type.items())),
        "readings_per_node": per_node,
        "readings_per_s": rates,
        "valid_readings": sum(1 for _, r in decoded.readings if r.valid),
        "seq_gaps": {str(k): v for k, v in sorted(st.seq_gaps.items())},
        "seq_duplicates": {str(k): v for k, v in sorted(st.seq_duplicates.items())},
        "seq_restarts": {str(k): v for k, v in sorted(st.seq_restarts.items())},
        "crc_failures": st.crc_failures,
        "malformed": st.malformed,
        "unknown_type": st.unknown_type,
        "version_mismatch": st.version_mismatch,
        "bytes_skipped": st.bytes_skipped,
        "events": [{"t_s": round(e.t_s, 3), "event": e.name, **e.fields}
                   for e in decoded.events],
        "hello": [asdict(h) for _, h in decoded.hellos[:1]],
        "ignored_trailing_bytes": decoded.ignored_trailing_bytes,
        "damaged_records": [{"offset": s.offset, "length": s.length, "reason": s.reason}
                            for s in decoded.skips],
        "time_repairs": decoded.time_repairs,
        "raw_damage": decoded.damage,
        "camera": camera_summary(raw_path(path).parent / CAMERA_FILE),
    }


def print_summary(info: dict[str, Any], out: TextIO) -> None:
    print(f"{info['file']}: {info['duration_s']} s, {info['serial_bytes']} serial bytes, "
          f"{info['frames_ok']} good frames {info['per_type']}", file=out)
    for node, count in info["readings_per_node"].items():
        print(f"  node {node}: {count} readings ({info['readings_per_s'][node]}/s), "
              f"{info['seq_gaps'].get(node, 0)} missing, "
              f"{info['seq_duplicates'].get(node, 0)} duplicated, "
              f"{info['seq_restarts'].get(node, 0)} restarts", file=out)
    print(f"  damaged: {info['crc_failures']} CRC failures, {info['malformed']} malformed, "
          f"{info['unknown_type']} unknown type, {info['version_mismatch']} other version, "
          f"{info['bytes_skipped']} bytes skipped", file=out)
    for ev in info["events"]:
        print(f"  event at {ev['t_s']} s: {ev['event']}", file=out)
    for line in info["raw_damage"]:  # skipped records with offsets, repaired times, torn tail
        print(f"  raw.bin: {line}", file=out)
    cam = info.get("camera")
    if cam is not None:
        coverage = ("" if cam["heading_coverage"] is None
                    else f" ({100 * cam['heading_coverage']:.1f} % of trusted)")
        src = cam["heading_sources"]
        by_source = ", ".join(f"{k} {n}" for k, n in src.items() if k != "none")
        print(f"  camera: {cam['frames']} frames, {cam['trusted']} trusted, heading on "
              f"{cam['with_heading']}{coverage}: {by_source}; markers seen "
              f"{cam['markers'] or 'none'}", file=out)


def _describe(msg: object) -> str:
    if isinstance(msg, Reading):
        return (f"reading node={msg.node_id} {msg.role} seq={msg.seq} rssi={msg.rssi_dbm} "
                f"flags=0x{msg.flags:02x} node_ms={msg.node_ms} coord_ms={msg.coord_ms}")
    if isinstance(msg, Hello):
        return (f"hello fw={msg.fw_version} protocol={msg.protocol_version} "
                f"channel={msg.channel} mac={msg.mac} baud={msg.baud} reason={msg.reason}")
    if isinstance(msg, Status):
        return (f"status coord_ms={msg.coord_ms} ring_overflows={msg.ring_overflows} "
                f"serial_overflows={msg.serial_overflows} rejected={msg.rejected} "
                f"nodes={len(msg.nodes)}")
    if isinstance(msg, Health):
        return (f"health coord_ms={msg.coord_ms} faults=0x{msg.faults:08x} "
                f"unknown_mac={msg.unknown_mac} malformed={msg.malformed} bad_tag={msg.bad_tag} "
                f"replayed={msg.replayed} stale={msg.stale} "
                f"unconfirmed_dropped={msg.unconfirmed_dropped}")
    if isinstance(msg, Heading):
        return (f"heading node={msg.node_id} seq={msg.seq} deg={msg.heading_deg:.2f} "
                f"flags=0x{msg.flags:02x} node_ms={msg.node_ms} coord_ms={msg.coord_ms}")
    return type(msg).__name__


def print_messages(path: Path | str, out: TextIO, as_json: bool) -> None:
    """One line per decoded message and per event, in recorded order; what the reader
    skipped as damaged (with byte offsets) goes to stderr at the end."""
    decoder = StreamDecoder()
    contents = read_raw_log(raw_path(path))
    for rec in contents.records:
        if rec.kind == KIND_EVENT:
            ev = dict(rec.event)
            event = LinkEvent(rec.t_s, str(ev.pop("event", "")), ev)
            item: Chunk | LinkEvent = event
            text = json.dumps({"t_s": rec.t_s, "event": event.name, **ev}) if as_json else \
                f"{rec.t_s:10.4f}  event {event.name} {ev}"
            print(text, file=out)
        elif rec.kind == KIND_SERIAL:
            item = Chunk(rec.t_s, rec.payload)
        else:
            continue
        for t_s, msg in decoder.feed(item):
            if as_json:
                print(json.dumps({"t_s": t_s, "type": type(msg).__name__.lower(),
                                  **asdict(msg)}, default=list), file=out)
            else:
                print(f"{t_s:10.4f}  {_describe(msg)}", file=out)
    for line in contents.damage_lines():
        print(f"{raw_path(path)}: {line}", file=sys.stderr)
