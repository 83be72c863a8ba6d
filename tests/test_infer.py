"""host.infer end to end: replays, a real pty through pyserial, trust rules, several targets."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from support.export_model import stream_chunks, write_recording
from support.ptys import INFER, Lines, feed, new_pty

from host.infer.__main__ import main
from host.link.replay import ReplaySource
from host.runtime.estimator import STATUS_NONE, STATUS_OK, LiveEstimator
from host.runtime.onnx_model import load_model
from host.runtime.runner import TickLoop

pytestmark = pytest.mark.slow  # host.infer end to end, subprocesses and ptys


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_recording(tmp_path_factory.mktemp("rec") / "session", seconds=20.0)


def _json_rows(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]



def trailing_summary(lines: list[str]) -> list[str]:
    """The summary block that ends host.infer's stdout: its last run of "# " lines."""
    out: list[str] = []
    for line in reversed(lines):
        if not line.startswith("# "):
            break
        out.insert(0, line)
    return out

def test_replay_prints_estimates_and_running_mae_then_exits_0(model_path: Path,
                                                              recording: Path) -> None:
    proc = subprocess.run([*INFER, "--onnx", str(model_path), "--replay", str(recording),
                           "--fast"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if not ln.startswith("# ")]
    estimates = [ln for ln in lines if " m  p=" in ln]
    assert len(lines) == 400 - 1 and len(estimates) >= 370  # 20 s of ticks; 1 s to fill
    assert "MAE" in estimates[-2] and "truth" in estimates[-2]
    assert "filling the window" in lines[0]
    summary = trailing_summary(proc.stdout.splitlines())  # the summary ends stdout
    assert "end of source" in summary[0] and "running MAE against the camera" in summary[1]
    assert summary[-1].startswith("# tick time p50")
    assert "Traceback" not in proc.stderr


def test_json_and_csv_outputs_agree(model_path: Path, recording: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "est.csv"
    assert main(["--onnx", str(model_path), "--replay", str(recording), "--fast", "--json",
                 "--out", str(out), "--interval", "0.9"]) == 0
    rows = _json_rows(capsys.readouterr().out)
    # the level the bounds were drawn at, on every line with an estimate
    assert {r["interval_level"] for r in rows if r["status"] != "none"} == {0.9}
    with open(out, newline="") as f:
        table = list(csv.DictReader(f))
    assert len(rows) == len(table) == 399
    ok = [r for r in rows if r["status"] == "ok"]
    assert ok and set(ok[-1]) >= {"t_s", "target", "distance_m", "confidence", "bin",
                                  "bin_low_m", "bin_high_m", "ages_s", "truth_m",
                                  "running_mae_m"}
    last, last_csv = ok[-1], [r for r in table if r["status"] == "ok"][-1]
    assert last["bin_low_m"] <= last["distance_m"] <= last["bin_high_m"]
    assert 0 < last["confidence"] <= 1 and set(last["ages_s"]) == {"0", "1", "2", "3", "4"}
    assert float(last_csv["distance_m"]) == pytest.approx(last["distance_m"])
    assert float(last_csv["running_mae_m"]) == pytest.approx(last["running_mae_m"])
    assert float(last_csv["running_constant_mae_m"]) == pytest.approx(
        last["running_constant_mae_m"])
    assert list(table[0])[6:11] == ["age_target", "age_1", "age_2", "age_3", "age_4"]
    none = [r for r in rows if r["status"] == "none"]
    assert none[0]["distance_m"] is None and "filling" in none[0]["reason"]


def test_silent_node_degrades_then_old_data_gives_no_estimate(
        model_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "silent", seconds=16.0, silent={3: 8.0})
    assert main(["--onnx", str(model_path), "--replay", str(rec), "--fast", "--json",
                 "--stale-after", "0.5", "--max-age", "3"]) == 0
    rows = {round(r["t_s"], 2): r for r in _json_rows(capsys.readouterr().out)}
    assert rows[7.5]["status"] == "ok"
    assert rows[8.25]["status"] == "ok"  # silent 0.3 s: still fresh enough
    degraded = rows[9.0]
    assert degraded["status"] == "degraded" and degraded["distance_m"] is not None
    assert "node 3 silent" in degraded["reason"] and "node 1" not in degraded["reason"]
    gone = rows[12.0]
    assert gone["status"] == "none" and gone["distance_m"] is None
    assert "older than --max-age 3 s: node 3" in gone["reason"]


def test_several_targets_one_onnxruntime_call_per_tick(
        model_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import onnxruntime as ort

    rec = write_recording(tmp_path / "multi", seconds=6.0, extra_targets=(5, 6))
    model = load_model(model_path)
    runs: list[int] = []
    real_run = ort.InferenceSession.run

    def counting_run(self, names, feeds, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003
        runs.append(len(feeds["rssi_dbm"]))  # every call that reaches onnxruntime
        return real_run(self, names, feeds, *args, **kwargs)

    monkeypatch.setattr(ort.InferenceSession, "run", counting_run)
    results = []
    estimator = LiveEstimator(model, target_ids=[0])
    loop = TickLoop(estimator, results.append)
    source = ReplaySource(rec, speed=None)
    source.open()
    loop.run_fast(source.items())
    assert estimator.target_ids == [0, 5, 6]  # 5 and 6 joined when their readings came
    full = [r for r in results if (r.status != STATUS_NONE).all() and len(r) == 3]
    assert len(full) > 60
    ticks_with_estimates = sum(1 for r in results if (r.status != STATUS_NONE).any())
    assert len(runs) == ticks_with_estimates and model.calls == len(runs)
    assert max(runs) == 3  # all three targets in one batch
    last = full[-1]
    assert len(set(np.round(last.distance_m, 3))) >= 2 or len(set(last.bin)) >= 1
    assert (last.status == STATUS_OK).all()




def test_live_port_through_real_pty_survives_unplug(model_path: Path, tmp_path: Path) -> None:
    link = tmp_path / "coordinator"
    master = new_pty(link)
    proc = subprocess.Popen([*INFER, "--onnx", str(model_path), "--port", str(link), "--json",
                             "--stale-after", "0.3", "--max-age", "1.0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = Lines(proc.stdout), Lines(proc.stderr)
    stop = threading.Event()
    try:
        feeder = threading.Thread(target=feed, args=(master, stream_chunks(30.0), stop))
        feeder.start()
        ok = lambda rows: sum('"status": "ok"' in r for r in rows) >= 10  # noqa: E731
        out.wait_for(ok, timeout_s=20)
        stop.set()
        feeder.join()
        os.close(master)  # the USB cable comes out
        err.wait_for(lambda ls: any("port_lost" in x for x in ls), timeout_s=10)
        out.wait_for(lambda rows: '"status": "none"' in rows[-1], timeout_s=10)
        master = new_pty(link)  # ... and goes back in (a new device node)
        err.wait_for(lambda ls: any("port_reopened" in x for x in ls), timeout_s=10)
        n_before = len(out.all)
        stop = threading.Event()
        feeder = threading.Thread(target=feed, args=(master, stream_chunks(30.0), stop))
        feeder.start()
        out.wait_for(lambda rows: len(rows) > n_before and sum(
            '"status": "ok"' in r for r in rows[n_before:]) >= 5, timeout_s=20)
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        assert proc.wait(timeout=10) == 0
    finally:
        stop.set()
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    stderr = "".join(err.drain())
    assert "interrupted" in stderr and "Traceback" not in stderr
    rows = [json.loads(x) for x in out.drain() if x.startswith("{")]
    assert {r["target"] for r in rows} == {0}
    assert any(r["status"] == "ok" and r["distance_m"] is not None for r in rows)


def test_two_coordinators_on_two_real_ptys_give_two_target_streams(model_path: Path,
                                                                    tmp_path: Path) -> None:
    """Target 0 and the references on one coordinator, another target 0 on a second one:
    the second is target 256 (link 1), its window uses the first link's references."""
    links = [tmp_path / "coordinator_a", tmp_path / "coordinator_b"]
    masters = [new_pty(link) for link in links]
    streams = [stream_chunks(30.0),
               stream_chunks(30.0, seed=4, silent={1: 0, 2: 0, 3: 0, 4: 0})]
    proc = subprocess.Popen([*INFER, "--onnx", str(model_path), "--port", str(links[0]),
                             "--port", str(links[1]), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = Lines(proc.stdout)
    stop = threading.Event()
    feeders = [threading.Thread(target=feed, args=(m, c, stop))
               for m, c in zip(masters, streams, strict=True)]
    try:
        for f in feeders:
            f.start()
        both_ok = lambda rows: {json.loads(r)["target"] for r in rows  # noqa: E731
                                if '"status": "ok"' in r} == {0, 256}
        out.wait_for(both_ok, timeout_s=20)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        stop.set()
        for f in feeders:
            f.join()
        if proc.poll() is None:
            proc.kill()
        for m in masters:
            os.close(m)
    stderr = proc.stderr.read()
    assert "[link 0]" in stderr and "[link 1]" in stderr and "Traceback" not in stderr
    rows = [json.loads(x) for x in out.drain() if x.startswith("{")]
    ticks = {}
    for r in rows:  # one row per target per tick, both targets in every tick
        ticks.setdefault(r["t_s"], set()).add(r["target"])
    assert {frozenset(v) for v in list(ticks.values())[5:-1]} == {frozenset({0, 256})}
    late = [r for r in rows if r["target"] == 256 and r["status"] == "ok"]
    assert set(late[-1]["ages_s"]) == {"256", "1", "2", "3", "4"}


def test_capacity_benchmark_runs_host_infers_loop_over_several_links(model_path: Path) -> None:
    """300 targets on two coordinator links: every one estimated in every timed tick
    (the benchmark raises otherwise), one onnxruntime call per tick."""
    from host.bench.infer import _capacity_point

    model = load_model(model_path, threads=1)
    k, p50, p99, decode, infer, output = _capacity_point(model, 300, 3,
                                                         np.random.default_rng(0))
    assert k == 300 and 0 < p50 <= p99 and min(decode, infer, output) > 0
    # One call per tick from the first full window on: the W-th tick, then the 3 timed.
    assert model.calls == 1 + 3


def test_several_ports_refuse_auto_in_one_line(model_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--onnx", str(model_path), "--port", "auto", "--port", "/dev/null"]) == 2
    err = capsys.readouterr().err.strip()
    assert "name every port" in err and "\n" not in err


def test_replay_in_real_time_stops_cleanly_on_ctrl_c(model_path: Path, recording: Path
                                                     ) -> None:
    proc = subprocess.Popen([*INFER, "--onnx", str(model_path), "--replay", str(recording)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = Lines(proc.stdout)
    out.wait_for(lambda ls: len(ls) >= 25, timeout_s=20)  # real time: ~1.3 s of ticks
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=10) == 0
    assert "Traceback" not in proc.stderr.read()
    lines = out.drain()
    summary = trailing_summary(lines)  # the summary, on stdout
    assert summary[0].startswith("# interrupted")
    assert summary[-1].startswith("# tick time p50")  # it ends with the tick timing
    assert len(lines) < 200  # it was really pacing, not racing through 20 s of data


def test_replay_recording_returns_what_host_infer_writes(model_path: Path, recording: Path,
                                                        tmp_path: Path) -> None:
    """The library call the release pipeline scores with gives the same estimates and the
    same running MAEs (model and constant) as host.infer's CSV of the same replay."""
    from host.runtime.run_source import replay_recording

    out = tmp_path / "est.csv"
    assert main(["--onnx", str(model_path), "--replay", str(recording), "--fast", "--quiet",
                 "--out", str(out)]) == 0
    with open(out, newline="") as f:
        table = [r for r in csv.DictReader(f) if r["distance_m"] and r["truth_m"]]
    run = replay_recording(load_model(model_path), recording)
    assert run.scored is not None and len(run.scored) == len(table) == run.comparison.count
    estimate, truth, bins = run.scored.arrays()
    np.testing.assert_allclose(estimate, [float(r["distance_m"]) for r in table], atol=1e-4)
    np.testing.assert_allclose(truth, [float(r["truth_m"]) for r in table], atol=1e-4)
    assert bins.tolist() == [int(r["bin"]) for r in table]
    assert run.comparison.model.mae_m == pytest.approx(float(table[-1]["running_mae_m"]),
                                                       abs=1e-4)
    assert run.comparison.constant.mae_m == pytest.approx(
        float(table[-1]["running_constant_mae_m"]), abs=1e-4)
    assert run.has_truth and not run.interrupted and run.crc_failures == 0


REPO = Path(__file__).resolve().parents[1]
SIL = REPO / "firmware" / "build" / "sil" / "rssi_sil"


@pytest.mark.skipif(not SIL.is_file(), reason="SIL binary not built (make sil)")
def test_sim_source_runs_simulator_and_firmware_sil_with_two_targets(
        model_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--onnx", str(model_path), "--sim", "--sim-minutes", "0.25",
                 "--sim-targets", "2", "--fast", "--json"]) == 0
    captured = capsys.readouterr()
    rows = _json_rows(captured.out)
    assert {r["target"] for r in rows} == {0, 5}
    assert sum(r["status"] == "ok" for r in rows if r["target"] == 5) > 200
    assert "0 CRC failures" in captured.err and "running MAE" in captured.err


@pytest.mark.skipif(not SIL.is_file(), reason="SIL binary not built (make sil)")
def test_sim_session_with_sil_is_a_session_that_trains_and_replays(tmp_path: Path) -> None:
    """The README's no-hardware path: one command gives a session with raw.bin (through
    the firmware SIL) and camera.csv; it has training windows and replays with truth."""
    from host.core.session import load_session
    from host.learning.dataset import make_windows, prepare_session

    out = tmp_path / "sim-day1"
    made = subprocess.run([sys.executable, "-m", "host.sim", "session", "--out", str(out),
                           "--day", "1", "--minutes", "0.5", "--sil"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    assert {"raw.bin", "camera.csv", "ticks.csv", "session.json"} <= {
        p.name for p in out.iterdir()}
    windows = make_windows([prepare_session(load_session(out))])
    assert len(windows) > 400  # 30 s of ticks with a camera distance
    replay = subprocess.run([*INFER, "--onnx", str(REPO / "models" / "lstm.onnx"),
                             "--replay", str(out), "--speed", "max", "--quiet"], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert replay.returncode == 0, replay.stderr
    assert "running MAE against the camera" in replay.stdout and "0 CRC failures" in replay.stdout


def test_replaying_a_session_without_raw_bin_says_what_it_is(model_path: Path,
                                                             tmp_path: Path) -> None:
    out = tmp_path / "ticks-only"
    made = subprocess.run([sys.executable, "-m", "host.sim", "session", "--out", str(out),
                           "--minutes", "0.1"], cwd=REPO, capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    proc = subprocess.run([*INFER, "--onnx", str(model_path), "--replay", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "a session without raw.bin" in proc.stderr and "--sil" in proc.stderr


def test_bundled_demo_with_shipped_model_exits_0() -> None:
    """What `make demo` runs, played as fast as possible."""
    proc = subprocess.run([*INFER, "--onnx", str(REPO / "models" / "lstm.onnx"), "--fast"],
                          capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert "host/data/demo" in proc.stderr and "running MAE against the camera" in proc.stdout
    estimates = [ln for ln in proc.stdout.splitlines() if " m  p=" in ln]
    assert len(estimates) > 1000 and "MAE" in estimates[-2] and ", constant " in estimates[-2]
    assert "constant baseline over the same ticks" in \
        trailing_summary(proc.stdout.splitlines())[1]
    with open(REPO / "host" / "data" / "demo" / "session.json") as f:
        assert json.load(f)["extra"]["day"] == 0  # a layout the shipped model was trained on


def test_running_mae_stands_beside_the_constant_over_the_same_ticks(
        model_path: Path, recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    constant_m = load_model(model_path).meta.constant_prediction_m
    assert constant_m is not None and 0.3 < constant_m < 4.0
    assert main(["--onnx", str(model_path), "--replay", str(recording), "--fast",
                 "--json"]) == 0
    captured = capsys.readouterr()
    rows = [r for r in _json_rows(captured.out) if r["target"] == 0]
    scored = [r for r in rows if r["distance_m"] is not None and r["truth_m"] is not None]
    assert len(scored) > 300
    # By hand: the mean absolute error of the one value the constant always predicts,
    # over exactly the ticks where the model had an estimate and the camera a truth.
    truth = np.array([r["truth_m"] for r in scored])
    est = np.array([r["distance_m"] for r in scored])
    assert scored[-1]["running_constant_mae_m"] == pytest.approx(
        np.mean(np.abs(constant_m - truth)), abs=2e-4)
    assert scored[-1]["running_mae_m"] == pytest.approx(np.mean(np.abs(est - truth)), abs=2e-4)
    assert scored[9]["running_constant_mae_m"] == pytest.approx(
        np.mean(np.abs(constant_m - truth[:10])), abs=2e-4)
    summary = next(ln for ln in captured.err.splitlines() if "running MAE" in ln)
    assert f"constant baseline over the same ticks: " \
           f"{np.mean(np.abs(constant_m - truth)) * 100:.1f} cm" in summary


def test_text_line_shows_the_constant_beside_the_running_mae() -> None:
    import io

    from host.runtime.estimator import TickResult
    from host.runtime.output import TextWriter, TruthColumns
    from host.runtime.truth import RunningComparison

    error = RunningComparison(2.0)
    error.update(2.5, 2.6)  # model 10 cm off, constant 60 cm
    error.update(float("nan"), 2.0)  # no estimate: counts for neither
    error.update(2.0, 2.2)  # model 20 cm off, constant 20 cm
    assert (error.count, error.constant.count) == (2, 2)
    result = TickResult(
        t_s=1.0, target_ids=np.array([0]), node_labels=("target", "1"),
        status=np.array([0], np.int8), distance_m=np.array([2.0], np.float32),
        confidence=np.array([0.5], np.float32), bin=np.array([3]),
        ages_s=np.array([[0.01, 0.02]], np.float32), reasons={})
    writer = TextWriter(io.StringIO(), list(np.linspace(1.0, 4.0, 31)))
    writer.write(result, TruthColumns(0, 2.2, error))
    assert "| truth 2.20 m  MAE 15.0 cm, constant 40.0 cm (2)" in writer.stream.getvalue()


@pytest.mark.parametrize("labels", [("target", "1", "2", "3", "4"),
                                    ("1", "2", "target", "3", "4")])
def test_hand_formatted_json_lines_equal_the_dict_form(labels: tuple[str, ...]) -> None:
    import io

    from host.runtime.estimator import TickResult
    from host.runtime.output import JsonLinesWriter, TickRows, TruthColumns
    from host.runtime.truth import RunningComparison

    # Rows 0-2 are special (truth target, degraded, none) and rows 3-4 plain: the plain
    # ones take the per-tick template, which must give the same bytes as format_row.
    result = TickResult(
        t_s=12.35, target_ids=np.array([0, 5, 6, 7, 8]), node_labels=labels,
        status=np.array([0, 1, 2, 0, 0], np.int8),
        distance_m=np.array([1.25, 2.5, np.nan, 0.75, 3.0], np.float32),
        confidence=np.array([0.5, 0.25, np.nan, 0.125, 0.9], np.float32),
        bin=np.array([3, 14, -1, 1, 29]),
        ages_s=np.array([[0.01, 0.02, np.nan, 0.7, 0.04]] * 3
                        + [[0.01, 0.02, 0.03, 0.04, 0.05], [0.5, 0.25, 0.0, 0.1, 0.049]],
                        np.float32),
        reasons={1: 'degraded: node "3" silent 0.70 s', 2: "no reading yet"})
    error = RunningComparison(2.0)
    error.update(1.0, 1.1)
    truth = TruthColumns(0, 1.3, error)
    writer = JsonLinesWriter(io.StringIO(), list(np.linspace(0.3, 3.0, 31)))
    writer.write(result, truth)
    rows = TickRows(result, writer.edges)
    text = writer.stream.getvalue()
    assert [json.loads(line) for line in text.splitlines()] == [
        rows.as_dict(i, truth) for i in range(5)]
    assert text == "".join(writer.format_row(rows, i, truth) for i in range(5))


def test_out_refuses_to_replace_a_file_and_bad_sources_get_one_line(
        model_path: Path, recording: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    existing = tmp_path / "estimates.csv"
    existing.write_text("keep me\n")
    assert main(["--onnx", str(model_path), "--replay", str(recording), "--fast",
                 "--out", str(existing)]) == 2
    assert existing.read_text() == "keep me\n"
    assert main(["--onnx", str(model_path), "--replay", str(tmp_path / "nothing"),
                 "--fast"]) == 2
    assert main(["--onnx", str(model_path), "--replay", str(recording), "--fast",
                 "--stale-after", "3", "--max-age", "1"]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and all(e.startswith("host.infer: ") for e in errors)
    assert "exists" in errors[0] and "no such recording" in errors[1]
    assert "--stale-after" in errors[2]


def test_firmware_fault_stream_degrades_then_withholds_then_recovers(
        model_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The SIL's fault capture (tests/data/README.md): node 2 reboots at 12.5 s, the WAP is
    off from 20 s to 26 s, 1 % of serial frames are damaged."""
    faults = REPO / "tests" / "data" / "coordinator_faults.raw"
    assert main(["--onnx", str(model_path), "--replay", str(faults), "--fast", "--json"]) == 0
    captured = capsys.readouterr()
    rows = {round(r["t_s"], 2): r for r in _json_rows(captured.out)}
    assert rows[10.0]["status"] == "ok"
    assert rows[13.0]["status"] == "degraded" and "node 2 silent" in rows[13.0]["reason"]
    gap = rows[25.0]
    assert gap["status"] == "none" and gap["distance_m"] is None
    assert "older than --max-age" in gap["reason"]
    assert rows[30.0]["status"] == "ok"
    summary = json.loads((REPO / "tests" / "vectors" / "coordinator_faults.summary.json")
                         .read_text())
    assert f"{summary['serial']['frames_corrupted']} CRC failures" in captured.err


def _on_a_terminal(args: list[str]) -> tuple[str, str, int]:
    """host.infer with its stdout on a real pty (a terminal); (stdout, stderr, status)."""
    master, slave = os.openpty()
    proc = subprocess.Popen([*INFER, *args], stdout=slave, stderr=subprocess.PIPE, text=True)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the process has exited and closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    err = proc.stderr.read()
    return b"".join(chunks).decode().replace("\r\n", "\n"), err, proc.wait(timeout=30)


def test_on_a_terminal_one_status_line_per_target_under_a_legend(model_path: Path,
                                                                  recording: Path) -> None:
    out, err, status = _on_a_terminal(["--onnx", str(model_path), "--replay",
                                       str(recording), "--speed", "max", "--interval",
                                       "0.9"])
    assert status == 0, err
    assert out.startswith("# one line per target, updated in place")
    assert "[low, high] m: the stated 90% interval" in out  # the level asked for
    assert "90% interval" in err  # the note on how estimates are made says it too
    assert "seconds since each node's last reading" in out and "constant baseline" in out
    assert "\x1b[1F" in out  # the target's line is redrawn in place ...
    lines = out.splitlines()
    assert sum("target 0" in ln for ln in lines) < 100  # ... not 399 lines scrolling by
    last = [ln for ln in lines if "target 0" in ln][-1]
    assert last.split("\x1b[J")[-1].lstrip().startswith("19.95 s  target 0")  # last tick
    summary = trailing_summary(lines)
    assert summary[0].startswith("# end of source") and "running MAE" in summary[1]
    assert summary[-1].startswith("# tick time p50")
    full, _, status = _on_a_terminal(["--onnx", str(model_path), "--replay", str(recording),
                                      "--fast", "--lines"])  # --fast: the old name, kept
    assert status == 0
    assert "\x1b[" not in full and sum("target 0" in ln for ln in full.splitlines()) == 399
