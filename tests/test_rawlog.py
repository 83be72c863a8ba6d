"""raw.bin: the writer's records read back exactly; a torn tail is ignored and counted."""

from __future__ import annotations

import os
import struct
import time

import pytest

from host.link.rawlog import (
    KIND_EVENT,
    KIND_SERIAL,
    MAGIC,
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
    assert path.read_bytes() == MAGIC + struct.pack("<IdB", 3, 1.5, 0) + b"abc"


@pytest.mark.parametrize("cut", [1, 5, 12, 13, 14])
def test_incomplete_last_record_is_ignored_and_counted(tmp_path, cut):
    path = tmp_path / "raw.bin"
    with RawLogWriter(path) as log:
        log.write_serial(0.1, b"first")
        log.write_serial(0.2, b"second")
    data = path.read_bytes()
    last_len = 13 + len(b"second")
    path.write_bytes(data[: len(data) - last_len + cut])
    contents = read_raw_log(path)
    assert [r.payload for r in contents.records] == [b"first"]
    assert contents.ignored_trailing_bytes == cut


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
