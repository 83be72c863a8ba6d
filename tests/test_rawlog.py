"""raw.bin: the writer's records read back exactly; a torn tail is ignored and counted;
damage is skipped to the next intact record and reported with its offset (format 2),
and format 1 files still read."""

from __future__ import annotations

import math
import os
import struct
import time
import zlib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.link.rawlog import (
    KIND_EVENT,
    KIND_SERIAL,
    MAGIC,
    MAGIC_V1,
    RECORD_MARK,
    RECORD_OVERHEAD,
    RawLogError,
    RawLogWriter,
    read_raw_log,
    serial_bytes,
)


def test_round_trip_serial_and_events(tmp_path):
    path = tmp_path / "raw.bin"
    with RawLogWriter(path) as log:
        log.write_event(0.0, "recording_started", port="/dev/ttyUSB0")
        log.write_serial(0.125, b"\x01\x02\x00")
        log.write_serial(0.25, b"")
        log.write_event(0.5, "port_lost", error="EIO")
    contents = read_raw_log(path)
    assert path.read_bytes()[:8] == MAGIC
    assert [(r.t_s, r.kind) for r in contents.records] == [
        (0.0, KIND_EVENT), (0.125, KIND_SERIAL), (0.25, KIND_SERIAL), (0.5, KIND_EVENT)]
    assert contents.records[1].payload == b"\x01\x02\x00"
    assert contents.events() == [(0.0, {"event": "recording_started", "port": "/dev/ttyUSB0"}),
                                 (0.5, {"event": "port_lost", "error": "EIO"})]
    assert contents.ignored_trailing_bytes == 0
    assert serial_bytes(contents) == b"\x01\x02\x00"


def test_layout_is_exactly_the_documented_one(tmp_path):
    path = tmp_path / "raw.bin"
    with RawLogWriter(path) as log:
        log.write_serial(1.5, b"abc")
    head = RECORD_MARK + struct.pack("<IdB", 3, 1.5, 0)
    assert path.read_bytes() == (MAGIC + head + struct.pack("<I", zlib.crc32(head)) + b"abc"
                                 + struct.pack("<I", zlib.crc32(b"abc")))


@pytest.mark.parametrize("cut", [1, 3, 5, 12, 13, 20, 21, 22, 26])
def test_incomplete_last_record_is_ignored_and_counted(tmp_path, cut):
    path = tmp_path / "raw.bin"
    with RawLogWriter(path) as log:
        log.write_serial(0.1, b"first")
        log.write_serial(0.2, b"second")
    data = path.read_bytes()
    last_len = RECORD_OVERHEAD + len(b"second")
    path.write_bytes(data[: len(data) - last_len + cut])
    contents = read_raw_log(path)
    assert [r.payload for r in contents.records] == [b"first"]
    assert contents.ignored_trailing_bytes == cut and not contents.skips


def test_reopening_appends_after_existing_records(tmp_path):
    path = tmp_path / "raw.bin"
    with RawLogWriter(path) as log:
        log.write_serial(0.1, b"a")
    with RawLogWriter(path) as log:
        log.write_serial(0.2, b"b")
    assert [r.payload for r in read_raw_log(path).records] == [b"a", b"b"]


def test_not_a_raw_log_is_a_clear_error(tmp_path):
    path = tmp_path / "raw.bin"
    path.write_bytes(b"hello world")
    with pytest.raises(RawLogError, match="not a raw log"):
        read_raw_log(path)
    with pytest.raises(RawLogError, match="not a raw log"):
        RawLogWriter(path)
    assert path.read_bytes() == b"hello world"  # refusing to append changed nothing
    with pytest.raises(RawLogError, match="cannot open"):
        read_raw_log(tmp_path / "missing.bin")


def test_fsync_happens_within_the_interval_even_when_idle(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    log = RawLogWriter(tmp_path / "raw.bin", fsync_interval_s=0.05)
    log.write_serial(0.0, b"x")  # the first write may come right after open: no fsync yet
    time.sleep(0.06)
    log.sync_if_due()  # idle call, as the recorder's main loop makes every 0.1 s
    assert len(synced) == 1
    log.sync_if_due()  # nothing new: no fsync
    time.sleep(0.06)
    log.sync_if_due()
    assert len(synced) == 1
    log.close()


def _log(path, n=50):
    with RawLogWriter(path) as log:
        log.write_event(0.0, "recording_started", port="/dev/x")
        for i in range(n):
            log.write_serial(0.05 * (i + 1), bytes([i]) * (10 + i % 7))
    return path.read_bytes()


def _record_offsets(data):
    return [r.offset for r in read_raw_log_bytes(data).records]


def read_raw_log_bytes(data, tmp=None):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "raw.bin"
        p.write_bytes(data)
        return read_raw_log(p)


@pytest.mark.parametrize("where", ["mark", "length", "time", "kind", "header_crc",
                                   "payload", "payload_crc"])
def test_one_damaged_record_costs_only_that_record(tmp_path, where):
    data = bytearray(_log(tmp_path / "raw.bin"))
    offsets = _record_offsets(bytes(data))
    victim = offsets[20]
    field_at = {"mark": 1, "length": 6, "time": 12, "kind": 16, "header_crc": 18,
                "payload": 22, "payload_crc": offsets[21] - 2}[where]
    pos = victim + field_at if where != "payload_crc" else field_at
    data[pos] ^= 0x40
    contents = read_raw_log_bytes(bytes(data))
    assert len(contents.records) == 50  # 51 written, one lost
    assert victim not in [r.offset for r in contents.records]
    assert [s.offset for s in contents.skips] == [victim]
    assert contents.skips[0].length == offsets[21] - victim
    assert contents.ignored_trailing_bytes == 0  # damage is not a torn tail
    assert any(f"byte {victim}" in line for line in contents.damage_lines())


def test_random_garbage_in_the_middle_resyncs(tmp_path):
    data = _log(tmp_path / "raw.bin", n=200)
    offsets = _record_offsets(data)
    cut = offsets[100] + 5
    damaged = data[:cut] + os.urandom(400) + data[cut:]
    contents = read_raw_log_bytes(damaged)
    # only the record that the garbage landed in is lost
    assert len(contents.records) == 200
    assert len(contents.skips) == 1 and contents.skips[0].offset == offsets[100]


def test_bad_event_json_and_unknown_kinds_are_skips_not_crashes(tmp_path):
    from host.link.rawlog import encode_record

    path = tmp_path / "raw.bin"
    body = (MAGIC + encode_record(0.0, KIND_EVENT, b'{"event": "ok"}')
            + encode_record(0.1, KIND_EVENT, b"{not json")
            + encode_record(0.2, KIND_EVENT, b"[1, 2]")
            + encode_record(0.3, 7, b"future")
            + encode_record(0.4, KIND_SERIAL, b"x"))
    path.write_bytes(body)
    contents = read_raw_log(path)
    assert [r.t_s for r in contents.records] == [0.0, 0.4]
    reasons = [s.reason for s in contents.skips]
    assert reasons == ["event record is not a JSON object"] * 2 + ["unknown record kind 7"]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e300, -5.0])
def test_impossible_and_backward_times_are_repaired(tmp_path, bad):
    path = tmp_path / "raw.bin"
    with RawLogWriter(path) as log:
        log.write_serial(1.0, b"a")
        log.write_serial(bad, b"b")
        log.write_serial(0.5, b"c")  # earlier than the record before: clamped
        log.write_serial(2.0, b"d")
    contents = read_raw_log(path)
    assert [r.t_s for r in contents.records] == [1.0, 1.0, 1.0, 2.0]
    assert len(contents.time_repairs) == 2


def test_format_1_files_still_read(tmp_path):
    path = tmp_path / "raw.bin"
    path.write_bytes(MAGIC_V1 + struct.pack("<IdB", 3, 1.5, 0) + b"abc"
                     + struct.pack("<IdB", 2, 1.6, 0) + b"de" + struct.pack("<IdB", 9, 1.7, 0))
    contents = read_raw_log(path)
    assert contents.version == 1
    assert [r.payload for r in contents.records] == [b"abc", b"de"]
    assert contents.ignored_trailing_bytes == 13
    with RawLogWriter(path) as log:  # continued in its own format
        log.write_serial(2.0, b"f")
    # the torn tail is now followed by a record: format 1 cannot tell, it reads on
    assert read_raw_log(path).version == 1


def test_format_1_damage_is_reported_not_silent(tmp_path):
    path = tmp_path / "raw.bin"
    path.write_bytes(MAGIC_V1 + struct.pack("<IdB", 3, 1.5, 0) + b"abc"
                     + struct.pack("<IdB", 0xFFFFFFF0, 1.6, 0) + b"x" * 100)
    contents = read_raw_log(path)
    assert [r.payload for r in contents.records] == [b"abc"]
    assert contents.ignored_trailing_bytes == 0
    assert contents.skips and contents.skips[0].offset == 8 + 16


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@pytest.mark.slow
@given(st.data())
def test_no_mutation_makes_the_reader_raise_or_invent_a_record(tmp_path, data):
    clean = tmp_path / "clean.bin"
    clean.unlink(missing_ok=True)  # hypothesis runs every example in the same tmp_path
    original = _log(clean, n=30)
    written = {(r.t_s, r.kind, r.payload) for r in read_raw_log_bytes(original).records}
    pos = data.draw(st.integers(len(MAGIC), len(original) - 1))
    junk = data.draw(st.binary(min_size=0, max_size=64))
    drop = data.draw(st.integers(0, 64))
    damaged = original[:pos] + junk + original[pos + drop:]
    contents = read_raw_log_bytes(damaged)
    assert all((r.t_s, r.kind, r.payload) in written for r in contents.records)
    # everything wholly before the damage survives
    before = [r for r in read_raw_log_bytes(original).records
              if r.offset + RECORD_OVERHEAD + len(r.payload) <= pos]
    assert contents.records[:len(before)] == before


def test_fuzz_benchmark_runs_and_finds_no_undetected_corruption(capsys):
    from host.bench.rawlog import main as bench

    assert bench(["--trials", "3", "--records", "300"]) == 0
    out = capsys.readouterr().out
    assert "undetected" in out and "format 2 undetected corruptions: 0" in out
