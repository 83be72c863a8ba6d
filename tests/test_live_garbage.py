"""The live path refuses garbage: implausible RSSI is never used whatever its flags,
nodes outside the layout are ignored and counted, and a source that cannot supply one
of the model's nodes is refused (a recording at once, a port after --node-wait)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import threading
from pathlib import Path

import pytest
from support.export_model import TICK_S, reading_frames, stream_chunks, write_recording
from support.ptys import INFER, Lines, feed, new_pty

from host.infer.__main__ import main
from host.link.protocol import FLAG_ASSOCIATED, Reading
from host.link.rawlog import RawLogWriter
from host.link.source import Chunk
from host.runtime.estimator import STATUS_NONE, LiveEstimator
from host.runtime.onnx_model import load_model
from host.runtime.runner import TickLoop

pytestmark = pytest.mark.slow  # host.infer end to end on hostile streams


@pytest.mark.parametrize("rssi, valid", [(-60, True), (-1, True), (-100, True), (0, False),
                                         (31, False), (-101, False), (-128, False),
                                         (127, False)])
def test_a_reading_flagged_valid_is_valid_only_in_the_chips_range(rssi: int,
                                                                  valid: bool) -> None:
    r = Reading(node_id=1, role="reference", seq=0, node_ms=0, rssi_dbm=rssi,
                flags=FLAG_ASSOCIATED, coord_ms=0)
    assert r.valid is valid


def _run(model_path: Path, values: dict[int, float], seconds: float = 3.0) -> TickLoop:
    model = load_model(model_path, threads=1)
    results = []
    loop = TickLoop(LiveEstimator(model, target_ids=[0]), results.append)
    for k in range(int(seconds / TICK_S)):
        t = k * TICK_S
        loop.feed(Chunk(t + 0.003, reading_frames(t, values, k)))
    loop.results = results  # type: ignore[attr-defined]
    return loop


@pytest.mark.parametrize("values", [
    {0: -128, 1: -60, 2: -61, 3: -62, 4: -63},  # the target below any real signal
    {0: -50, 1: 0, 2: -61, 3: -62, 4: -63},  # a reference at 0 dBm
    {0: -50, 1: -60, 2: 31, 3: -62, 4: -63},  # a reference at the failure value
])
def test_implausible_rssi_never_gives_an_estimate(model_path: Path,
                                                  values: dict[int, float]) -> None:
    loop = _run(model_path, values)
    assert loop.stats.ticks > 40
    assert all((r.status == STATUS_NONE).all() for r in loop.results)  # type: ignore[attr-defined]
    assert loop.stats.implausible_readings == int(3.0 / TICK_S)  # one a tick, all refused
    assert loop.stats.estimates == 0


def test_the_estimator_itself_rejects_out_of_range_values(model_path: Path) -> None:
    est = LiveEstimator(load_model(model_path, threads=1), target_ids=[0])
    for v in (31.0, 0.0, -128.0, float("nan"), 1e30):
        est.add(0.0, 1, v)
    assert est.rejected_readings == 5
    assert est.unheard_references() == [1, 2, 3, 4] and not est.target_heard()
    est.add(0.1, 0, -50.0, is_target=True)
    est.add(0.1, 2, -60.0)
    assert est.unheard_references() == [1, 3, 4] and est.target_heard()


def test_a_target_not_in_the_recordings_layout_is_ignored_and_counted(
        model_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "s", seconds=6.0)
    with RawLogWriter(rec / "raw.bin") as log:  # a stray target 9 keeps talking
        for t_s, data in stream_chunks(6.0, extra_targets=(9,)):
            log.write_serial(t_s + 6.0, data)
    assert main(["--onnx", str(model_path), "--replay", str(rec), "--fast", "--json"]) == 0
    out, err = capsys.readouterr()
    rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert rows and {r["target"] for r in rows} == {0}
    ignored = int(err.split(" from nodes not in the layout")[0].rsplit("; ", 1)[-1])
    assert ignored == 120  # one reading of node 9 a tick for 6 s


def test_a_recording_without_a_reference_the_model_needs_is_refused(
        model_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = tmp_path / "s"
    write_recording(rec, seconds=4.0, silent={3: 0.0})  # node 3 never says anything
    assert main(["--onnx", str(model_path), "--replay", str(rec), "--fast"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "reference node 3 never sends a valid reading" in err[0]
    # and a session.json that has no place for node 4
    other = tmp_path / "t"
    shutil.copytree(write_recording(tmp_path / "u", seconds=4.0), other)
    meta = json.loads((other / "session.json").read_text())
    meta["nodes"] = [n for n in meta["nodes"] if n["node_id"] != 4]
    (other / "session.json").write_text(json.dumps(meta))
    assert main(["--onnx", str(model_path), "--replay", str(other), "--fast"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "session.json: no reference node 4" in err[0]


def test_a_port_without_one_of_the_models_nodes_is_refused_after_the_wait(
        model_path: Path, tmp_path: Path) -> None:
    link = tmp_path / "coordinator"
    master = new_pty(link)
    stop = threading.Event()
    feeder = threading.Thread(target=feed, args=(master, stream_chunks(20.0,
                                                                        silent={2: 0.0}),
                                                  stop))
    feeder.start()
    try:
        proc = subprocess.run([*INFER, "--onnx", str(model_path), "--port", str(link),
                               "--quiet", "--node-wait", "1.5"], capture_output=True,
                              text=True, timeout=60)
    finally:
        stop.set()
        feeder.join()
        os.close(master)
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("host.infer: error: ") and "reference node(s) 2" in last
    assert "--node-wait 1.5 s" in last and "Traceback" not in proc.stderr


def _with_bad_times(rec: Path) -> None:
    from host.link.rawlog import read_raw_log

    records = read_raw_log(rec / "raw.bin").records
    (rec / "raw.bin").unlink()
    bad = {100: 1e300, 200: float("nan"), 300: float("inf"), 350: -40.0}
    with RawLogWriter(rec / "raw.bin") as log:
        for k, r in enumerate(records):
            log.write_serial(bad.get(k, r.t_s), r.payload)


def test_record_times_of_1e300_or_nan_neither_hang_nor_crash_replay_or_rebuild(
        model_path: Path, tmp_path: Path) -> None:
    rec = write_recording(tmp_path / "s", seconds=20.0)
    _with_bad_times(rec)
    proc = subprocess.run([*INFER, "--onnx", str(model_path), "--replay", str(rec), "--fast",
                           "--quiet"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "4 record time(s) replaced" in proc.stderr and "byte " in proc.stderr
    assert "Traceback" not in proc.stderr
    rebuilt = subprocess.run([*INFER[:2], "host.collect", "rebuild", str(rec)],
                             capture_output=True, text=True, timeout=60)
    assert rebuilt.returncode == 0, rebuilt.stderr
    assert "4 record time(s) replaced" in rebuilt.stdout


def test_replay_says_where_raw_bin_was_damaged(model_path: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from host.link.rawlog import read_raw_log

    rec = write_recording(tmp_path / "s", seconds=8.0)
    raw = rec / "raw.bin"
    victim = read_raw_log(raw).records[60].offset
    data = bytearray(raw.read_bytes())
    data[victim + 30] ^= 0xFF  # inside the payload: its CRC no longer matches
    raw.write_bytes(bytes(data))
    assert main(["--onnx", str(model_path), "--replay", str(rec), "--fast", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"byte {victim}:" in err and "payload CRC mismatch" in err


def _layout_file(path: Path, references: tuple[int, ...] = (1, 2, 3, 4)) -> Path:
    nodes = [{"node_id": 0, "role": "target"}] + [
        {"node_id": r, "role": "reference", "x_m": 1.0 + r, "y_m": -1.0} for r in references]
    path.write_text(json.dumps({"wap": {"x_m": 0.0, "y_m": 1.376}, "nodes": nodes}))
    return path


def test_a_target_not_in_a_ports_layout_is_ignored_and_counted(model_path: Path,
                                                               tmp_path: Path) -> None:
    """A live port with --layout: a stray target 9 gets no stream, is said once and
    counted in the summary, while target 0 is estimated as usual."""
    link = tmp_path / "coordinator"
    master = new_pty(link)
    stop = threading.Event()
    feeder = threading.Thread(target=feed, args=(
        master, stream_chunks(30.0, extra_targets=(9,)), stop))
    proc = subprocess.Popen([*INFER, "--onnx", str(model_path), "--port", str(link),
                             "--layout", str(_layout_file(tmp_path / "room.json")), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = Lines(proc.stdout)
    feeder.start()
    try:
        out.wait_for(lambda rows: sum('"status": "ok"' in r for r in rows) >= 20,
                     timeout_s=30)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        stop.set()
        feeder.join()
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    err = proc.stderr.read()
    rows = [json.loads(x) for x in out.drain() if x.startswith("{")]
    assert {r["target"] for r in rows} == {0}
    assert "targets: 0, from --layout" in err and "Traceback" not in err
    assert err.count("target 9 is not in the layout") == 1
    summary = next(x for x in err.splitlines() if "from nodes not in the layout" in x)
    ignored = int(summary.split(" from nodes not in the layout")[0].rsplit("; ", 1)[-1])
    assert ignored >= 20 and "(target 9 among them)" in summary


@pytest.mark.parametrize("case, needle", [
    ("no reference 4", "no reference node 4 that the model needs"),
    ("a replay", "--layout is for --port"),
    ("not JSON", "not valid JSON"),
])
def test_a_bad_layout_is_refused_in_one_line(model_path: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str], case: str,
                                             needle: str) -> None:
    layout = _layout_file(tmp_path / "room.json",
                          (1, 2, 3) if case == "no reference 4" else (1, 2, 3, 4))
    if case == "not JSON":
        layout.write_text('{"wap": ')
    source = ["--replay", str(write_recording(tmp_path / "s", seconds=2.0))] \
        if case == "a replay" else ["--port", str(tmp_path / "nothing-here")]
    assert main(["--onnx", str(model_path), *source, "--layout", str(layout)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    if case != "a replay":
        assert str(layout) in err[0]
