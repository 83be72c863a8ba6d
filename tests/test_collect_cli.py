"""The other subcommands (dump, rebuild), recording with the camera, auto-detection."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import serial.tools.list_ports
from serial.tools.list_ports_common import ListPortInfo
from support.camera import CORNERS_M, lawnmower, write_video
from support.recorder import start_recorder, wait_for_port_open
from support.streams import Player, PtyDevice, coordinator_stream

from host.collect.__main__ import main
from host.collect.record import RecordOptions, record
from host.core.camera_file import read_camera
from host.core.sankhe2019 import WAP
from host.core.session import load_session, read_meta
from host.link.protocol import Reading, encode_frame
from host.link.rawlog import KIND_SERIAL, RawLogWriter, encode_record, read_raw_log
from host.runtime.truth import CameraTruth
from host.sim.camera_render import project

pytestmark = pytest.mark.slow  # host.collect in subprocesses on real ptys

ROOT = Path(__file__).resolve().parents[1]


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "host.collect", *args], cwd=ROOT,
                          capture_output=True, text=True)


@pytest.fixture
def recorded(tmp_path) -> Path:
    """A session written from a synthetic stream through the raw log writer."""
    stream = coordinator_stream(5.0, seed=3)
    out = tmp_path / "session"
    out.mkdir()
    (out / "session.json").write_text(json.dumps({
        "name": "s", "source": "collect", "tick_s": 0.05, "wap": {"x_m": 0.0, "y_m": 1.376},
        "nodes": [{"node_id": 0, "role": "target"}] + [
            {"node_id": i, "role": "reference", "x_m": x, "y_m": y}
            for i, (x, y) in zip((1, 2, 3, 4), CORNERS_M, strict=True)]}))
    with RawLogWriter(out / "raw.bin") as log:
        for t, data in stream.chunks:
            log.write_serial(t, data)
    with open(out / "raw.bin", "ab") as f:
        f.write(encode_record(9.0, KIND_SERIAL, b"abcdef")[:10])  # torn, as a crash leaves it
    return out


def test_dump_lists_messages_and_sums_them_up(recorded):
    text = cli("dump", str(recorded))
    assert text.returncode == 0, text.stderr
    lines = text.stdout.splitlines()
    assert lines[0].split()[1:3] == ["hello", "fw=1.0.0"]
    assert sum("reading node=" in line for line in lines) == 500
    summary = cli("dump", str(recorded / "raw.bin"), "--summary", "--json")
    info = json.loads(summary.stdout)
    assert info["readings_per_node"] == {str(n): 100 for n in range(5)}
    assert info["per_type"] == {"hello": 1, "reading": 500, "status": 5}
    assert info["crc_failures"] == 0 and info["ignored_trailing_bytes"] == 10
    as_json = [json.loads(line) for line in cli("dump", str(recorded), "--json").stdout.split(
        "\n") if line]
    assert as_json[1]["type"] == "reading" and as_json[1]["rssi_dbm"] < 0
    human = cli("dump", str(recorded), "--summary").stdout
    assert "node 0: 100 readings" in human and "torn tail: the last 10 bytes" in human


def test_rebuild_derives_ticks_and_is_repeatable(recorded):
    first = cli("rebuild", str(recorded))
    assert first.returncode == 0, first.stderr
    assert "clock segment" in first.stdout and "torn tail: the last 10 bytes" in first.stdout
    table = (recorded / "ticks.csv").read_bytes()
    assert cli("rebuild", str(recorded)).returncode == 0
    assert (recorded / "ticks.csv").read_bytes() == table
    ticks = load_session(recorded).ticks
    assert len(ticks) >= 95
    assert np.nanmax(ticks.age_s) < 0.06  # aligned on the coordinator's 50 ms cadence
    assert read_meta(recorded).firmware["mac"] == "5c:cf:7f:01:02:03"  # from HELLO


def test_rebuild_and_dump_of_missing_or_foreign_files_fail_cleanly(tmp_path):
    assert cli("rebuild", str(tmp_path)).returncode == 2
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"PK\x03\x04 a zip file")
    result = cli("dump", str(junk))
    assert result.returncode == 2 and "not a raw log" in result.stderr
    assert result.stderr.count("\n") == 1


def test_help_lists_every_command_and_record_is_the_default():
    text = cli("--help").stdout
    for command in ("record", "dump", "rebuild", "calibrate", "import-sankhe2019"):
        assert command in text
    missing_out = cli("--port", "loop://")
    assert missing_out.returncode == 2 and "--out" in missing_out.stderr


def test_calibrate_as_the_readme_says_needs_no_camera_with_points(tmp_path):
    """README step 2 (`calibrate --camera 0 --points ...`) on a machine without that
    camera writes cal.json, which README step 3 reads (`--calibration cal.json`)."""
    points = [f"{u:.3f},{v:.3f}" for u, v in (project(x, y) for x, y in CORNERS_M)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    marker = subprocess.run([sys.executable, "-m", "host.collect", "marker", "7"],
                            cwd=tmp_path, capture_output=True, text=True, env=env)
    assert marker.returncode == 0 and "200 mm across" in marker.stdout, marker.stderr
    printed = cv2.imread(str(tmp_path / "marker_7.png"), cv2.IMREAD_GRAYSCALE)
    corners, ids, _ = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(
        cv2.aruco.DICT_4X4_50)).detectMarkers(printed)
    assert printed.shape == (800, 800) and ids is not None and ids.ravel().tolist() == [7]
    run = subprocess.run([sys.executable, "-m", "host.collect", "calibrate", "--camera",
                          str(tmp_path / "no-such-camera.avi"), "--points", *points,
                          "--marker", "0=7"],
                         cwd=tmp_path, capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("wrote cal.json")
    assert "note: no preview" in run.stderr
    assert json.loads((tmp_path / "cal.json").read_text())["markers"] == {"0": 7}
    saved = json.loads((tmp_path / "cal.json").read_text())["calibration"]
    assert saved["pixel_points"][0] == pytest.approx([float(p) for p in points[0].split(",")])
    assert not (tmp_path / "cal.png").exists()


def test_record_with_camera_video_gives_distance_on_ticks(tmp_path):
    """Serial from a pty and ground truth from a video file, in one session."""
    video = tmp_path / "ceiling.avi"
    positions = lawnmower(40)  # 2 s at 20 fps
    write_video(video, positions)
    calibration = tmp_path / "calibration.json"
    points = [f"{u:.3f},{v:.3f}" for u, v in (project(x, y) for x, y in CORNERS_M)]
    assert cli("calibrate", "--points", *points, "--out", str(calibration)).returncode == 0
    layout = tmp_path / "layout.json"
    layout.write_text(json.dumps({"wap": {"x_m": WAP.x_m, "y_m": WAP.y_m}, "nodes": [
        {"node_id": 0, "role": "target"}, *({"node_id": i, "role": "reference", "x_m": x,
                                             "y_m": y}
                                            for i, (x, y) in zip((1, 2, 3, 4), CORNERS_M,
                                                                 strict=True))]}))
    device = PtyDevice(tmp_path / "ttyUSB0")
    out = tmp_path / "session"
    try:
        proc = start_recorder("--port", str(device.link), "--out", str(out), "--camera",
                              str(video), "--calibration", str(calibration), "--layout",
                              str(layout), "--quiet")
        wait_for_port_open(device, proc)
        Player(device, coordinator_stream(2.6).chunks, speed=1.0).run()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        device.close()
    assert proc.returncode == 0, err
    assert "camera: 40 frames, 100.0% with a detection, 0 from the marker" in err
    camera = read_camera(out / "camera.csv")
    assert len(camera) == 40 and all(s.quality > 0 for s in camera)
    errors = [math.hypot(s.x_m - x, s.y_m - y) for s, (x, y) in zip(camera, positions,
                                                                    strict=True)]
    assert max(errors) < 0.01
    # The red patch alone: heading from the motion, flagged so (driving along +x).
    assert all(s.marker_id is None for s in camera) and camera[0].heading_source == "none"
    assert {s.heading_source for s in camera[2:]} == {"motion"}
    assert all(abs((s.heading_deg + 180) % 360 - 180) < 5 for s in camera[2:])
    meta = read_meta(out)
    assert meta.camera["calibration"]["pixel_points"][0] == pytest.approx(
        [float(v) for v in points[0].split(",")])
    ticks = load_session(out).ticks
    have = ~np.isnan(ticks.distance_m)
    assert have.sum() >= 30  # ~2 s of camera at 20 Hz ticks
    expected = np.hypot(ticks.x_m[have] - WAP.x_m, ticks.y_m[have] - WAP.y_m)
    assert np.allclose(ticks.distance_m[have], expected, atol=2e-4)  # CSV keeps 0.1 mm


def _record_pty(tmp_path: Path, out: Path, *flags: str, seconds: float = 2.6
                ) -> tuple[subprocess.Popen, str]:
    """A recording from a real pty fed a synthetic coordinator stream: (process, stderr)."""
    device = PtyDevice(tmp_path / f"ttyUSB-{out.name}")
    try:
        proc = start_recorder("--port", str(device.link), "--out", str(out), "--quiet", *flags)
        wait_for_port_open(device, proc)
        Player(device, coordinator_stream(seconds).chunks, speed=1.0).run()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        device.close()
    return proc, err


def test_marker_heading_round_trips_through_record_rebuild_and_replay(tmp_path):
    """A marker robot on video: camera.csv gets its heading (arena frame, through MJPEG);
    rebuild keeps it, dump sums it up, a replay of raw.bin carries the same camera.csv,
    and the live truth reads it back."""
    video = tmp_path / "ceiling.avi"
    positions = lawnmower(40)
    headings = np.linspace(10.0, 350.0, len(positions))  # all the way round
    write_video(video, positions, headings=headings, marker_id=7)
    calibration = tmp_path / "calibration.json"
    points = [f"{u:.3f},{v:.3f}" for u, v in (project(x, y) for x, y in CORNERS_M)]
    made = cli("calibrate", "--points", *points, "--out", str(calibration), "--marker", "0=7")
    assert made.returncode == 0, made.stderr
    assert json.loads(calibration.read_text())["markers"] == {"0": 7}
    out = tmp_path / "session"
    proc, err = _record_pty(tmp_path, out, "--camera", str(video), "--calibration",
                            str(calibration))
    assert proc.returncode == 0, err
    assert "camera: 40 frames, 100.0% with a detection, 40 from the marker" in err
    camera = read_camera(out / "camera.csv")
    assert len(camera) == 40 and all(s.heading_source == "marker" and s.marker_id == 7
                                     for s in camera)
    error = (np.array([s.heading_deg for s in camera]) - headings + 180.0) % 360.0 - 180.0
    assert float(np.sqrt(np.mean(error ** 2))) < 3.0
    assert read_meta(out).camera["marker"]["followed"] == 7

    recorded = (out / "camera.csv").read_bytes()
    rebuilt = cli("rebuild", str(out))
    assert rebuilt.returncode == 0 and "40 camera fixes (40 with a heading)" in rebuilt.stdout
    assert (out / "camera.csv").read_bytes() == recorded
    info = json.loads(cli("dump", str(out), "--summary", "--json").stdout)["camera"]
    assert info["with_heading"] == 40 and info["heading_coverage"] == 1.0
    assert info["heading_sources"]["marker"] == 40 and info["markers"] == {"7": 40}
    assert "heading on 40 (100.0 % of trusted)" in cli("dump", str(out), "--summary").stdout

    replay = tmp_path / "replay"
    again = cli("--port", str(out / "raw.bin"), "--out", str(replay), "--speed", "max",
                "--quiet")
    assert again.returncode == 0, again.stderr
    assert (replay / "camera.csv").read_bytes() == recorded
    meta = read_meta(replay)
    assert meta.camera["marker"]["followed"] == 7
    truth = CameraTruth.from_session(replay, meta, meta.tick_s)
    t = camera[10].t_s
    shown = truth.heading_at(round(t / meta.tick_s) * meta.tick_s)
    assert shown is not None and shown[1] == "marker"
    assert abs((shown[0] - camera[10].heading_deg + 180) % 360 - 180) < 15.0


def test_camera_without_calibration_or_unreadable_is_refused(tmp_path):
    result = cli("--port", "loop://", "--out", str(tmp_path / "s"), "--camera", "7")
    assert result.returncode == 2 and "--calibration" in result.stderr
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize(("flags", "message"), [
    (["--marker", "3=7"], "node 3 is not a target in the layout"),
    (["--marker", "0=50"], "marker 50 of node 0 is not an id of DICT_4X4_50"),
    (["--marker", "0:7"], "--marker '0:7' is not NODE=ID"),
    (["--marker", "0=7", "--marker", "0=8"], "node 0 is given twice"),
])
def test_bad_marker_flags_are_one_line_errors(tmp_path, flags, message):
    points = [f"{u:.3f},{v:.3f}" for u, v in (project(x, y) for x, y in CORNERS_M)]
    run = cli("calibrate", "--points", *points, "--out", str(tmp_path / "c.json"), *flags)
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and message in run.stderr
    assert not (tmp_path / "c.json").exists()


def test_a_calibration_with_a_bad_marker_map_is_refused_before_recording(tmp_path):
    points = [f"{u:.3f},{v:.3f}" for u, v in (project(x, y) for x, y in CORNERS_M)]
    cal = tmp_path / "c.json"
    assert cli("calibrate", "--points", *points, "--out", str(cal)).returncode == 0
    raw = json.loads(cal.read_text())
    cal.write_text(json.dumps({**raw, "markers": {"0": "seven"}}))
    video = tmp_path / "v.avi"
    write_video(video, lawnmower(2))
    run = cli("--port", "loop://", "--out", str(tmp_path / "s"), "--camera", str(video),
              "--calibration", str(cal))
    assert run.returncode == 2 and "marker 'seven' of node 0" in run.stderr
    assert run.stderr.count("\n") == 1 and not (tmp_path / "s").exists()


def test_record_without_port_finds_the_coordinator_and_says_which(tmp_path, monkeypatch):
    """In-process so USB enumeration can be faked; the port itself is a real pty."""
    device = PtyDevice(tmp_path / "ttyUSB3")
    info = ListPortInfo(str(device.link), skip_link_detection=True)
    info.vid, info.pid = 0x1A86, 0x7523
    monkeypatch.setattr(serial.tools.list_ports, "comports", lambda: [info])
    stream = coordinator_stream(2.0)

    def coordinator() -> None:
        while not device.drain_input():
            time.sleep(0.01)
        Player(device, stream.chunks, speed=2.0).run()

    threading.Thread(target=coordinator, daemon=True).start()
    log = tmp_path / "log.txt"
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        with open(log, "w") as f:
            summary = record(RecordOptions(out=tmp_path / "s", port=None, duration_s=2.0,
                                           quiet=True), log=f)
    finally:
        signal.signal(signal.SIGINT, handlers[0])
        signal.signal(signal.SIGTERM, handlers[1])
        device.close()
    assert f"recording from {device.link} (CH340, auto-detected)" in log.read_text()
    assert summary.frames_ok > 0 and summary.stopped_by == "duration reached"


def test_main_returns_2_on_bad_input_without_traceback(tmp_path, capsys):
    assert main(["rebuild", str(tmp_path / "nothing")]) == 2
    assert capsys.readouterr().err.startswith("host.collect: error: ")


def test_rebuild_survives_a_camera_row_torn_by_a_kill(recorded):
    (recorded / "camera.csv").write_text("t_s,x_m,y_m,quality\n1.0000,0.5,0.2,0.9\n"
                                         "1.0500,0.5,0.2,0.9\n1.1000,0.51")
    assert cli("rebuild", str(recorded)).returncode == 0
    ticks = load_session(recorded).ticks
    have = np.flatnonzero(~np.isnan(ticks.distance_m))
    assert ticks.t_s[have] == pytest.approx([1.0, 1.05])  # the torn row is dropped
    assert ticks.distance_m[have] == pytest.approx([math.hypot(0.5, 0.2 - 1.376)] * 2,
                                                   abs=1e-4)


def test_nodes_missing_from_the_layout_join_the_session(recorded):
    stream = coordinator_stream(1.0, seed=4)
    last_ms = stream.readings[-1].coord_ms
    (recorded / "raw.bin").unlink()
    with RawLogWriter(recorded / "raw.bin") as log:
        for t, data in stream.chunks:
            log.write_serial(t, data)
        for k in range(1, 4):  # a second target (id 7) the layout does not list
            reading = Reading(7, "target", k, 900 + 50 * k, -61, 0x01, last_ms - 200 + 50 * k)
            log.write_serial(stream.chunks[-1][0] + 0.05 * k, encode_frame(reading))
    assert cli("rebuild", str(recorded)).returncode == 0
    meta = read_meta(recorded)
    assert meta.node_ids == (0, 1, 2, 3, 4, 7) and meta.nodes[-1].role == "target"
    assert meta.extra["nodes_added_from_stream"] == [7]
    ticks = load_session(recorded).ticks
    assert -61 in ticks.rssi_dbm[:, ticks.column(7)]


def test_camera_whose_frames_do_not_match_the_calibration_is_refused(tmp_path):
    video = tmp_path / "small.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (640, 360))
    for _ in range(3):
        writer.write(np.zeros((360, 640, 3), np.uint8))
    writer.release()
    calibration = tmp_path / "calibration.json"
    points = [f"{u:.3f},{v:.3f}" for u, v in (project(x, y) for x, y in CORNERS_M)]
    first = tmp_path / "first.avi"
    write_video(first, lawnmower(1))
    assert cli("calibrate", "--camera", str(first), "--points", *points, "--out",
               str(calibration)).returncode == 0
    result = cli("--port", "loop://", "--out", str(tmp_path / "s"), "--camera", str(video),
                 "--calibration", str(calibration))
    assert result.returncode == 2
    assert "delivers 640x360 frames" in result.stderr and "1280x720" in result.stderr
    assert not (tmp_path / "s").exists()


def test_session_without_camera_is_refused_for_training_with_the_way_out(recorded):
    """A recording made without --camera (e.g. of a bare SIL raw.bin) has no ground truth:
    training says so and names the two ways to get it."""
    from host.core.session import SessionError
    from host.learning.dataset import make_windows, prepare_session

    assert cli("rebuild", str(recorded)).returncode == 0
    with pytest.raises(SessionError, match="s: no camera distance at all.*--camera.*--sil"):
        make_windows([prepare_session(load_session(recorded))])
def _damage_middle_record(raw: Path) -> int:
    """Flip a bit in the length of the middle record; its byte offset."""
    records = read_raw_log(raw).records
    victim = records[len(records) // 2].offset
    data = bytearray(raw.read_bytes())
    data[victim + 5] ^= 0x10
    raw.write_bytes(bytes(data))
    return victim


def test_a_damaged_record_costs_only_itself_and_every_tool_says_where(recorded):
    before = json.loads(cli("dump", str(recorded), "--summary", "--json").stdout)
    victim = _damage_middle_record(recorded / "raw.bin")
    summary = cli("dump", str(recorded), "--summary", "--json")
    assert summary.returncode == 0, summary.stderr
    info = json.loads(summary.stdout)
    assert [d["offset"] for d in info["damaged_records"]] == [victim]
    assert info["ignored_trailing_bytes"] == 10  # the torn tail is still told apart
    # one chunk lost: at most the frames it touched, not the rest of the file
    assert info["frames_ok"] >= before["frames_ok"] - 3
    human = cli("dump", str(recorded), "--summary").stdout
    assert f"byte {victim}:" in human and "damaged" in human
    messages = cli("dump", str(recorded))
    assert f"byte {victim}:" in messages.stderr
    rebuilt = cli("rebuild", str(recorded))
    assert rebuilt.returncode == 0 and f"byte {victim}:" in rebuilt.stdout
    assert len(load_session(recorded).ticks) >= 95
