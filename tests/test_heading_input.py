"""A target's heading from outside (issue 24, 2c) and from its board's gyro (2b) on the
host: JSON-lines records validated, the age limit, and end to end through host.infer
(a file with a recording, the SIL's gyro frames in a replay)."""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support.firmware import build_sil

from host.infer.__main__ import main as infer_main
from host.link.heading_input import (
    HeadingInputError,
    HeadingRecord,
    HeadingSources,
    HeadingStore,
    HeadingStream,
    HeadingTimeline,
    HeadingWatch,
    parse_heading_line,
    read_heading_file,
)
from host.link.replay import ReplaySource
from host.runtime.estimator import LiveEstimator, TickResult
from host.runtime.onnx_model import load_model
from host.runtime.run_source import run_source
from host.sim.sil_recording import DEMO_RECORDING

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "lstm.onnx"


def write_lines(path: Path, rows: list[object]) -> Path:
    path.write_text("".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in rows))
    return path


# --- records and sources ------------------------------------------------------------------


def test_a_record_is_validated_and_wrapped() -> None:
    p = parse_heading_line('{"t_s": 1.5, "target": 3, "heading_deg": -90}', need_t_s=True)
    assert (p.target, p.heading_deg, p.t_s) == (3, 270.0, 1.5)
    assert parse_heading_line("   ") is None and parse_heading_line("# a comment") is None
    for bad, why in [('{"target": 0, "heading_deg": 1}', "no 't_s'"),
                     ('{"t_s": 1, "heading_deg": 1}', "'target' must be a node id"),
                     ('{"t_s": 1, "target": true, "heading_deg": 1}', "'target' must be"),
                     ('{"t_s": 1, "target": 0, "heading_deg": "north"}', "finite number"),
                     ('{"t_s": 1, "target": 0, "heading_deg": NaN}', "finite number"),
                     ('{"t_s": -1, "target": 0, "heading_deg": 1}', "must not be negative"),
                     ('[1, 2]', "expected a JSON object"),
                     ('{"t_s": 1, "target": 0, "heading', "not JSON")]:
        with pytest.raises(ValueError, match=why):
            parse_heading_line(bad, need_t_s=True)


def test_a_bad_file_line_is_named(tmp_path: Path) -> None:
    path = write_lines(tmp_path / "h.jsonl", [{"t_s": 0.0, "target": 0, "heading_deg": 1.0},
                                              "# skipped", {"t_s": 0.1, "target": 0}])
    with pytest.raises(HeadingInputError) as info:
        read_heading_file(path)
    assert str(info.value) == f"{path}:3: no 'heading_deg'"
    (tmp_path / "bin").write_bytes(b"\xff\xfe")
    with pytest.raises(HeadingInputError, match="not UTF-8"):
        read_heading_file(tmp_path / "bin")
    with pytest.raises(HeadingInputError, match="no heading records"):
        read_heading_file(write_lines(tmp_path / "empty", ["", "# nothing"]))


def test_a_heading_older_than_its_limit_is_not_used() -> None:
    store = HeadingStore("mqtt", max_age_s=1.0)
    assert store.latest(0, 5.0).heading_deg is None and not store.latest(0, 5.0).stale
    store.put(HeadingRecord(10.0, 0, 45.0))
    store.put(HeadingRecord(9.0, 0, 10.0))  # older than what is there: kept out
    heading, age, source = store.latest(0, 10.5)  # the API: (heading_deg | None, age_s, name)
    assert (heading, age, source) == (45.0, 0.5, "mqtt")
    fix = store.latest(0, 11.5)
    assert fix.heading_deg is None and fix.stale and fix.age_s == 1.5
    assert fix.describe() == "heading from mqtt 1.50 s old > limit 1 s: not used"
    watch = HeadingWatch()
    assert watch.changes(0, store.latest(0, 10.5)).startswith("target 0: heading 45.0 deg")
    assert watch.changes(0, store.latest(0, 10.6)) is None  # no change, no line
    assert watch.changes(0, fix).endswith("not used")


def test_the_first_usable_source_wins() -> None:
    mqtt, gyro = HeadingStore("mqtt", 1.0), HeadingStore("gyro", 5.0)
    both = HeadingSources([mqtt, gyro])  # the outside source first, as the estimator has it
    mqtt.put(HeadingRecord(0.0, 0, 10.0))
    gyro.put(HeadingRecord(0.5, 0, 200.0))  # fresher, but in its own frame: not mixed in
    assert both.latest(0, 0.8) == mqtt.latest(0, 0.8)
    assert both.latest(0, 3.0) == gyro.latest(0, 3.0)  # mqtt too old for its limit
    assert both.latest(0, 9.0).stale and both.latest(0, 9.0).source == "mqtt"
    watch = HeadingWatch()
    assert "from mqtt" in watch.changes(0, both.latest(0, 0.8))
    assert watch.changes(0, both.latest(0, 3.0)).startswith("target 0: heading 200.0 deg "
                                                            "from gyro")  # took over: said
    gyro_only = HeadingSources([gyro])
    assert gyro_only.latest(0, 9.0).stale  # none usable: the too-old one, marked so
    timeline = HeadingTimeline("file", [HeadingRecord(t, 0, t * 10) for t in (1.0, 2.0)], 0.5)
    assert timeline.latest(0, 0.5).heading_deg is None  # nothing taken yet at 0.5 s
    assert timeline.latest(0, 1.4).heading_deg == 10.0
    assert timeline.latest(0, 1.9).stale and timeline.latest(0, 2.0).heading_deg == 20.0


def test_a_live_stream_counts_and_skips_bad_lines() -> None:
    arrivals = iter([100.0, 101.0, 102.0])  # the tick clock at each good line's arrival
    lines = io.StringIO('{"target": 0, "heading_deg": 30}\nnot json\n'
                        '{"target": 0, "heading_deg": 31, "t_unix": 1000.0}\n'
                        '{"target": 1, "heading_deg": 5}\n')
    stream = HeadingStream(lines, clock=lambda: next(arrivals), max_age_s=1.0,
                           unix_clock=lambda: 1000.25)
    stream.start()
    stream._thread.join(5)
    assert stream.counters.accepted == 3 and stream.counters.rejected == 1
    assert stream.counters.errors == ["stdin:2: not JSON (Expecting value)"]
    # t_unix 0.25 s before the host's clock: the heading is that much older on arrival.
    assert tuple(stream.latest(0, 101.0)) == (31.0, 0.25, "stdin")
    assert stream.latest(0, 102.0).stale and tuple(stream.latest(1, 102.0)) == (5.0, 0.0, "stdin")
    assert "3 headings accepted, 1 rejected" in stream.summary()


# --- end to end through host.infer ----------------------------------------------------------


def demo_headings(path: Path) -> Path:
    """Target 0 turning at 10 deg/s, 10 Hz, from 0 to 20 s, silent until 40 s, then on."""
    times = [k / 10 for k in range(0, 200)] + [k / 10 for k in range(400, 600)]
    return write_lines(path, [{"t_s": t, "target": 0, "heading_deg": 10.0 * t}
                              for t in times])


def test_infer_with_a_bad_heading_file_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    bad = write_lines(tmp_path / "h.jsonl", [{"t_s": 0.0, "target": 0, "heading_deg": 1.0},
                                             {"t_s": 0.1, "target": "zero", "heading_deg": 2}])
    rc = infer_main(["--replay", str(DEMO_RECORDING), "--speed", "max", "--quiet",
                     "--heading-from", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err == [f"host.infer: error: {bad}:2: 'target' must be a node id (an integer "
                   ">= 0), got 'zero'"]
    rc = infer_main(["--replay", str(DEMO_RECORDING), "--speed", "max", "--quiet",
                     "--heading-from", "mqtt"])
    assert rc == 2 and "--heading-from mqtt needs --mqtt URL" in capsys.readouterr().err
    rc = infer_main(["--port", "loop://", "--quiet", "--heading-from", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == [f"host.infer: error: --heading-from {bad}: a file's t_s is on a "
                               "recording's clock; with --port give '-' (a live stream on "
                               "stdin) or 'mqtt'"]


@pytest.mark.slow
def test_infer_takes_a_heading_file_and_says_when_it_is_too_old(tmp_path, capsys) -> None:
    path = demo_headings(tmp_path / "odometry.jsonl")
    rc = infer_main(["--replay", str(DEMO_RECORDING), "--speed", "max", "--quiet",
                     "--heading-from", str(path), "--heading-max-age", "0.5"])
    err = capsys.readouterr().err
    assert rc == 0
    assert f"heading: the boards' gyros and {path} (400 headings of target(s) 0)" in err
    notes = [line for line in err.splitlines() if line.startswith("# heading: target 0")]
    # Used, too old in the gap, used again, too old after the file's end (the demo is 90 s).
    assert len(notes) == 4, err
    assert notes[0] == "# heading: target 0: heading 0.0 deg from file, 0.05 s old"
    assert notes[1] == "# heading: target 0: heading from file 0.55 s old > limit 0.5 s: " \
                       "not used"
    assert notes[2] == "# heading: target 0: heading 40.0 deg from file, 0.00 s old"
    assert notes[3] == notes[1]


@pytest.mark.slow
def test_ticks_carry_the_file_heading_and_its_age(tmp_path) -> None:
    model = load_model(MODEL)
    timeline = HeadingTimeline("file", read_heading_file(demo_headings(tmp_path / "h.jsonl")),
                               max_age_s=0.5)
    estimator = LiveEstimator(model, target_ids=[0], only_targets=[0], headings=[timeline],
                              heading_max_age_s=0.5)
    results: list[TickResult] = []
    source = ReplaySource(DEMO_RECORDING, speed=math.inf)
    source.open()
    try:
        run_source(model, source, estimator, on_tick=lambda r, _: results.append(r))
    finally:
        source.close()
    t = np.array([r.t_s for r in results])
    deg = np.array([float(r.heading_deg[0]) for r in results])
    age = np.array([float(r.heading_age_s[0]) for r in results])
    early = (t > 1.0) & (t < 19.9)
    assert np.allclose(deg[early], (10 * np.floor(t[early] * 10 + 1e-6) / 10) % 360, atol=1e-3)
    assert (age[early] < 0.1 + 1e-9).all()
    gap = (t > 20.5) & (t < 39.9)
    assert np.isnan(deg[gap]).all() and (age[gap] > 0.5).all()  # too old: not used
    assert {r.heading_source[0] for r in results if 20.5 < r.t_s < 39.9} == {"file"}
    assert np.isfinite(deg[(t > 40.0) & (t < 59.9)]).all()


# --- the board's gyro, through the SIL and a replay -----------------------------------------


@pytest.mark.slow
def test_a_gyro_recording_replays_with_the_boards_heading(tmp_path) -> None:
    firmware = ROOT / "firmware"
    build_sil()
    trace, headings, raw = tmp_path / "t.csv", tmp_path / "h.csv", tmp_path / "raw.bin"
    subprocess.run([sys.executable, str(firmware / "sil" / "make_trace.py"), "--out",
                    str(trace), "--seconds", "40", "--headings", str(headings)],
                   check=True, capture_output=True)
    subprocess.run([str(firmware / "build" / "sil" / "rssi_sil"), "--trace", str(trace),
                    "--gyro", str(headings), "--duration", "40", "--out", str(raw)],
                   check=True, capture_output=True)
    model = load_model(MODEL)
    estimator = LiveEstimator(model, target_ids=[0])
    results: list[TickResult] = []
    notes: list[str] = []
    source = ReplaySource(raw, speed=math.inf)
    source.open()
    try:
        run = run_source(model, source, estimator, on_tick=lambda r, _: results.append(r),
                         on_event=notes.append)
    finally:
        source.close()
    assert run.stats.headings >= 790 and run.stats.unusable_headings == 0
    assert "firmware 2.1.0" in notes[0]
    heading_notes = [n for n in notes if n.startswith("heading:")]
    assert len(heading_notes) == 1 and heading_notes[0].startswith("heading: target 0: heading ")
    assert "from gyro" in heading_notes[0]  # used from the first tick on, never too old
    late = [r for r in results if r.t_s > 1.0]
    assert {r.heading_source[0] for r in late} == {"gyro"}
    assert max(float(r.heading_age_s[0]) for r in late) < 0.1  # 20 Hz, never too old
    t = np.array([r.t_s for r in late])
    est = np.array([float(r.heading_deg[0]) for r in late])
    rows = np.loadtxt(headings, delimiter=",", skiprows=1)
    truth = np.interp(t, rows[:, 0], rows[:, 2])
    err = np.radians(est - truth)
    offset = math.atan2(np.sin(err).mean(), np.cos(err).mean())
    assert np.abs(np.degrees(np.angle(np.exp(1j * (err - offset))))).max() < 5.0


@pytest.mark.slow
def test_infer_reads_headings_from_stdin_and_skips_a_bad_line() -> None:
    lines = "\n".join(['{"target": 0, "heading_deg": 10}', "not json",
                       '{"target": 0, "heading_deg": 11}', '{"target": 0, "heading_deg": 12}'])
    proc = subprocess.run([sys.executable, "-m", "host.infer", "--replay", str(DEMO_RECORDING),
                           "--speed", "20", "--quiet", "--heading-from", "-"], cwd=ROOT,
                          input=lines + "\n", capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    notes = [line for line in proc.stderr.splitlines() if line.startswith("# heading: target 0")]
    assert "from stdin" in notes[0] and notes[0].startswith("# heading: target 0: heading 1")
    assert notes[-1].endswith("> limit 1 s: not used")  # nothing more came: too old
    assert "heading input stdin: 3 headings accepted, 1 rejected (first: stdin:2: not JSON " \
           "(Expecting value))" in proc.stderr


def test_infer_takes_the_cameras_heading_before_the_gyros(tmp_path, capsys) -> None:
    """--heading-from camera on a simulated session whose target also has a gyro: the
    camera's heading (the marker's, an absolute one) is used; the gyro stands by."""
    from host.sim.sil_recording import simulate_recording

    session = simulate_recording(tmp_path / "s", day=0, minutes=0.5, seed=5, gyro=True)
    rc = infer_main(["--replay", str(session), "--speed", "max", "--quiet",
                     "--heading-from", "camera"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert f"{session / 'camera.csv'} (the camera's headings of target 0)" in err
    notes = [line for line in err.splitlines() if line.startswith("# heading: target 0")]
    assert len(notes) == 1 and "from camera" in notes[0]
    assert "# heading: 599 gyro HEADING frames (0 not used" in err
    rc = infer_main(["--speed", "max", "--quiet", "--heading-from", "camera"])  # the demo
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == [f"host.infer: error: {DEMO_RECORDING / 'camera.csv'}: no "
                               "trusted frame with a heading (an older camera.csv, or no "
                               "marker and no motion)"]
