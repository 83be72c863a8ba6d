"""`python -m host.collect record` as a user runs it: a subprocess reading a real pty
through pyserial, fed with a coordinator stream."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from support.recorder import ROOT, start_recorder, wait_for_port_open
from support.streams import Player, PtyDevice, coordinator_stream, recorded_stream

from host.collect.rebuild import decode_raw, rebuild_session
from host.core.camera_file import CameraSample, write_camera
from host.core.session import load_session, read_meta
from host.link.protocol import Hello, Reading, decode_all
from host.link.rawlog import read_raw_log, serial_bytes

pytestmark = pytest.mark.slow  # host.collect in subprocesses on real ptys


@pytest.fixture
def device(tmp_path):
    dev = PtyDevice(tmp_path / "ttyUSB-coordinator")
    yield dev
    dev.close()


def clean_stream(seconds: float):
    """The SIL's clean capture when the firmware has produced it, else a synthetic one."""
    return recorded_stream("coordinator_clean.raw") or coordinator_stream(seconds)


def record_stream(device: PtyDevice, out: Path, chunks, speed: float) -> str:
    """Record `chunks` played into the pty; SIGINT once they are through; stderr."""
    proc = start_recorder("--port", str(device.link), "--out", str(out), "--quiet")
    wait_for_port_open(device, proc)
    Player(device, chunks, speed=speed).run()
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    return err


def test_sixty_second_stream_is_recorded_with_every_frame(device, tmp_path):
    stream = coordinator_stream(60.0)
    out = tmp_path / "session"
    err = record_stream(device, out, stream.chunks, speed=20.0)  # 60 s of stream in ~3 s
    assert "recorded" in err and "(SIGINT)" in err
    recorded = serial_bytes(read_raw_log(out / "raw.bin"))
    assert recorded == stream.data  # byte for byte: nothing dropped, nothing added
    messages, stats = decode_all(recorded)
    assert messages == stream.messages and stats.crc_failures == 0
    assert len([m for m in messages if isinstance(m, Reading)]) == 60 * 20 * 5
    meta = read_meta(out)
    assert meta.firmware["mac"] == "5c:cf:7f:01:02:03"
    assert meta.extra["stopped_by"] == "SIGINT"
    session = load_session(out)  # ticks.csv written at the end
    assert len(session.ticks) > 0.9 * 60 / 0.05 / 20  # ticks span the (compressed) stream


def test_sil_capture_is_recorded_with_every_frame(device, tmp_path):
    stream = recorded_stream("coordinator_clean.raw")
    if stream is None:
        pytest.skip("tests/data/coordinator_clean.raw not produced by the SIL yet")
    out = tmp_path / "session"
    record_stream(device, out, stream.chunks, speed=20.0)
    recorded = serial_bytes(read_raw_log(out / "raw.bin"))
    assert recorded == stream.data
    hello = next(m for m in stream.messages if isinstance(m, Hello))
    assert read_meta(out).firmware["mac"] == hello.mac


def test_kill9_keeps_every_frame_received_up_to_a_second_before(device, tmp_path):
    stream = clean_stream(10.0)
    out = tmp_path / "session"
    proc = start_recorder("--port", str(device.link), "--out", str(out), "--quiet")
    wait_for_port_open(device, proc)
    player = Player(device, stream.chunks, speed=1.0)
    player.start()
    time.sleep(3.0)
    killed_at = time.monotonic()
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=10)
    player.stop.set()
    player.join()
    sent_before = max(n for t, n in player.sent if t <= killed_at - 1.0)
    contents = read_raw_log(out / "raw.bin")  # reopens: a torn tail is ignored, not fatal
    recorded = serial_bytes(contents)
    assert len(recorded) >= sent_before
    assert stream.data.startswith(recorded)
    messages, stats = decode_all(recorded[:sent_before])
    assert messages == decode_all(stream.data[:sent_before])[0]
    assert stats.crc_failures == 0
    # The killed session rebuilds from what survived.
    rebuilt = subprocess.run([sys.executable, "-m", "host.collect", "rebuild", str(out)],
                             cwd=ROOT, capture_output=True, text=True)
    assert rebuilt.returncode == 0, rebuilt.stderr
    assert len(load_session(out).ticks) >= 30


def test_unplug_and_replug_reopens_and_records_the_gap(device, tmp_path):
    stream = coordinator_stream(4.0)
    half = len(stream.chunks) // 2
    out = tmp_path / "session"
    proc = start_recorder("--port", str(device.link), "--out", str(out), "--quiet")
    wait_for_port_open(device, proc)
    first = Player(device, stream.chunks[:half], speed=4.0)
    first.start()
    first.join()
    time.sleep(0.3)
    device.unplug()
    time.sleep(0.5)
    device.plug()  # a new pty: the link now points at a different /dev/pts/N
    replugged_at = time.monotonic()
    wait_for_port_open(device, proc, timeout_s=2.0)  # reopened (and asked for HELLO again)
    reopen_delay = time.monotonic() - replugged_at
    second = Player(device, stream.chunks[half:], speed=4.0)
    second.start()
    second.join()
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert reopen_delay < 2.0
    events = [e for _, e in read_raw_log(out / "raw.bin").events()]
    names = [e["event"] for e in events]
    assert names == ["recording_started", "port_lost", "port_reopened", "recording_stopped"]
    assert 0.4 < events[2]["gap_s"] < 2.6
    decoded = decode_raw(out / "raw.bin")
    assert [r for _, r in decoded.readings] == stream.readings  # both halves, every reading
    assert decoded.stats.crc_failures == 0


def test_sigterm_ends_cleanly_with_summary_and_ticks(device, tmp_path):
    stream = coordinator_stream(3.0)
    out = tmp_path / "session"
    proc = start_recorder("--port", str(device.link), "--out", str(out))
    wait_for_port_open(device, proc)
    Player(device, stream.chunks, speed=2.0).run()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "readings per node {0: 60, 1: 60, 2: 60, 3: 60, 4: 60}" in err
    assert "ticks.csv:" in err
    ticks = load_session(out).ticks
    assert ticks.node_ids == (0, 1, 2, 3, 4)
    assert (ticks.rssi_dbm[5:] < 0).all()  # every node heard after the first ticks


def test_duration_stops_a_scripted_run_and_status_lines_report_rates(device, tmp_path):
    out = tmp_path / "session"
    proc = start_recorder("--port", str(device.link), "--out", str(out), "--duration", "2.5",
                          "--status-every", "0.5")
    wait_for_port_open(device, proc)
    Player(device, coordinator_stream(2.0).chunks, speed=1.0).run()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert read_meta(out).extra["stopped_by"] == "duration reached"
    status = [line for line in err.splitlines() if "readings/s" in line]
    assert len(status) >= 3
    busy = status[len(status) // 2]  # mid-stream: every node at its 20 Hz
    rates = dict(pair.split(":") for pair in busy.split("readings/s ")[1].split(" |")[0].split())
    assert sorted(rates) == ["0", "1", "2", "3", "4"]
    assert all(8.0 < float(r) < 40.0 for r in rates.values()), busy  # ~20, loaded CI aside
    assert "lost 0 crc 0" in busy and "coordinator dropped 0" in busy and " MB" in busy


def test_no_such_port_is_one_line_error_and_nothing_created(tmp_path):
    out = tmp_path / "session"
    proc = start_recorder("--port", str(tmp_path / "ttyNOPE"), "--out", str(out))
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert err.count("\n") == 1 and err.startswith("host.collect: error: cannot open serial port")
    assert not out.exists()


def test_port_that_is_not_a_coordinator_is_refused(device, tmp_path):
    out = tmp_path / "session"
    device.write(b"")
    proc = start_recorder("--port", str(device.link), "--out", str(out))
    wait_for_port_open(device, proc)
    device.write(b"AT+GMR\r\nOK\r\n" * 20)  # a modem, say: bytes, never a valid frame
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "not a coordinator" in err and err.count("\n") == 1
    assert not out.exists()


def test_existing_session_is_never_overwritten(device, tmp_path):
    out = tmp_path / "session"
    out.mkdir()
    (out / "raw.bin").write_bytes(b"RSSIRAW1precious")
    proc = start_recorder("--port", str(device.link), "--out", str(out))
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "already holds a session" in err
    assert (out / "raw.bin").read_bytes() == b"RSSIRAW1precious"


def test_recording_can_be_replayed_as_the_source(device, tmp_path):
    stream = coordinator_stream(2.0)
    first = tmp_path / "first"
    record_stream(device, first, stream.chunks, speed=4.0)
    track = [CameraSample(0.1 * k, 1.0 + 0.01 * k, 1.5, 1.0) for k in range(30)]
    write_camera(first / "camera.csv", track)  # as if a camera had recorded too
    rebuild_session(first)
    copy = tmp_path / "copy"
    rec = subprocess.run([sys.executable, "-m", "host.collect", "--port", str(first / "raw.bin"),
                          "--out", str(copy), "--speed", "max", "--quiet"],
                         cwd=ROOT, capture_output=True, text=True)
    assert rec.returncode == 0, rec.stderr
    assert serial_bytes(read_raw_log(copy / "raw.bin")) == stream.data
    original, replayed = load_session(first).ticks, load_session(copy).ticks
    assert json.dumps(original.rssi_dbm.tolist()) == json.dumps(replayed.rssi_dbm.tolist())
    assert all(isinstance(r, Reading) for _, r in decode_raw(copy / "raw.bin").readings)
    # The copy keeps the recorded time span (not the fraction of a second the replay took).
    span = decode_raw(first / "raw.bin").duration_s
    assert abs(decode_raw(copy / "raw.bin").duration_s - span) < 0.05 and span > 0.5
    assert abs(read_meta(copy).extra["duration_s"] - read_meta(first).extra["duration_s"]) < 0.5
    # ... and the camera track, whose times still match: the copy has ground truth.
    assert (copy / "camera.csv").read_bytes() == (first / "camera.csv").read_bytes()
    assert read_meta(copy).camera["copied_from"] == str(first / "camera.csv")
    assert np.isfinite(load_session(copy).ticks.distance_m).sum() > 10


def test_fault_stream_counts_damage_without_losing_good_frames(device, tmp_path):
    stream = recorded_stream("coordinator_faults.raw")
    if stream is None:
        pytest.skip("tests/data/coordinator_faults.raw not produced by the SIL yet")
    out = tmp_path / "session"
    record_stream(device, out, stream.chunks, speed=20.0)
    assert serial_bytes(read_raw_log(out / "raw.bin")) == stream.data
    decoded = decode_raw(out / "raw.bin")
    _, expected = decode_all(stream.data)
    assert decoded.stats.frames_ok == expected.frames_ok
    assert decoded.stats.crc_failures == expected.crc_failures > 0
    assert os.path.getsize(out / "ticks.csv") > 0


SIL = ROOT / "firmware" / "build" / "sil" / "rssi_sil"


def test_live_sil_coordinator_through_its_pty(tmp_path):
    """The real firmware sources (SIL build) serve a pty; the recorder keeps every
    frame from the moment it opened the port, and the SIL answers its HELLO request."""
    if not SIL.is_file():
        pytest.skip("SIL not built (make sil)")
    trace = tmp_path / "trace.csv"
    trace.write_text("t_s,node_id,rssi_dbm\n" + "".join(
        f"{t * 0.25:.2f},{n},{-50 - n - (t % 7)}\n" for t in range(120) for n in range(5)))
    sil_raw = tmp_path / "sil.raw"
    # The SIL starts its 12 simulated seconds (2.4 s of wall time at 5x) once the recorder
    # has the pty open (--wait-open: the recorder's start-up takes seconds on a loaded
    # machine), then keeps the pty open 5 s more; the recorder is stopped in that window
    # (once the SIL closes the pty, its number is free for any other process).
    sil = subprocess.Popen([str(SIL), "--trace", str(trace), "--pty", "--speed", "5",
                            "--duration", "12", "--linger", "5", "--wait-open", "120",
                            "--out", str(sil_raw)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pty_path = sil.stdout.readline().removeprefix("pty: ").strip()
    out = tmp_path / "session"
    proc = start_recorder("--port", pty_path, "--out", str(out), "--quiet")
    assert sil.stdout.readline().strip() == "opened", sil.communicate()
    opened = time.monotonic()
    time.sleep(max(0.0, opened + 12 / 5 + 1.0 - time.monotonic()))
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    sil.communicate(timeout=30)
    assert proc.returncode == 0, err
    everything = serial_bytes(read_raw_log(sil_raw))
    recorded = serial_bytes(read_raw_log(out / "raw.bin"))
    assert len(recorded) > 0.9 * len(everything)  # all but what came before pyserial's flush
    assert everything.endswith(recorded)  # a suffix: all from the open on, nothing else
    # The boot HELLO, or the answer to the recorder's request if it opened too late
    # for that (a request sent while the coordinator boots goes unanswered; it is
    # repeated).
    hellos = [m for m in decode_all(recorded)[0] if isinstance(m, Hello)]
    assert hellos
    assert read_meta(out).firmware["fw_version"] == hellos[0].fw_version


def test_ctrl_c_while_the_port_is_probed_keeps_what_the_probe_read(device, tmp_path):
    """A Ctrl-C that lands while the recorder still waits for the coordinator's HELLO
    ends the session once the probe is done, with the frames it read: not an interrupt
    that loses them (it used to escape before the stop handlers were installed)."""
    stream = coordinator_stream(1.0)
    out = tmp_path / "session"
    proc = start_recorder("--port", str(device.link), "--out", str(out), "--quiet")
    wait_for_port_open(device, proc)  # its HELLO request came: the probe is on
    proc.send_signal(signal.SIGINT)
    Player(device, stream.chunks, speed=4.0).run()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and read_meta(out).extra["stopped_by"] == "SIGINT"
    recorded = serial_bytes(read_raw_log(out / "raw.bin"))
    assert recorded and stream.data.startswith(recorded)
    assert any(isinstance(m, Hello) for m in decode_all(recorded)[0])


def test_duration_of_a_fast_replay_is_recorded_time(device, tmp_path):
    """--duration counts session time, which for a replay is the recorded time: a
    replay at max speed stops 1 s into the recording, not after 1 s of wall time."""
    stream = coordinator_stream(3.0)
    first = tmp_path / "first"
    record_stream(device, first, stream.chunks, speed=1.0)
    copy = tmp_path / "copy"
    rec = subprocess.run([sys.executable, "-m", "host.collect", "--port", str(first),
                          "--out", str(copy), "--speed", "max", "--duration", "1.0"],
                         cwd=ROOT, capture_output=True, text=True)
    assert rec.returncode == 0, rec.stderr
    assert "(duration reached)" in rec.stderr
    decoded = decode_raw(copy / "raw.bin")
    assert 0.9 < max(t for t, _ in decoded.readings) < 1.1
    assert read_meta(copy).extra["stopped_by"] == "duration reached"
