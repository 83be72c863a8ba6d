"""Acceptance of the firmware link, run on the host: the real node and
coordinator sources in the software-in-the-loop build (firmware/sil), their
serial bytes decoded by host.link.protocol."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
import serial
from support.firmware import build_sil

from host.link.protocol import (
    HELLO_REASON_BOOT,
    HELLO_REASON_CHANNEL,
    HELLO_REASON_REQUEST,
    FrameDecoder,
    Health,
    Hello,
    HelloRequest,
    Reading,
    Status,
    decode_all,
    encode_frame,
)
from host.link.rawlog import KIND_SERIAL, read_raw_log, serial_bytes

pytestmark = pytest.mark.slow  # the firmware SIL build

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
SIL = FIRMWARE / "build" / "sil" / "rssi_sil"
MAKE_TRACE = FIRMWARE / "sil" / "make_trace.py"


@pytest.fixture(scope="module")
def sil() -> Path:
    # make is a no-op when the binary is up to date; it rebuilds after source edits.
    return build_sil()


@pytest.fixture(scope="module")
def trace(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("trace") / "trace.csv"
    subprocess.run([sys.executable, str(MAKE_TRACE), "--out", str(path), "--seconds", "61"],
                   check=True, capture_output=True)
    return path


def run_sil(sil: Path, trace: Path, out: Path, *args: str) -> dict:
    summary = out.with_suffix(".json")
    proc = subprocess.run([str(sil), "--trace", str(trace), "--out", str(out),
                           "--summary-json", str(summary), *args],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return json.loads(summary.read_text())


def decode_file(path: Path):
    return decode_all(serial_bytes(read_raw_log(path)))


def test_clean_60s_five_nodes_6000_readings(sil, trace, tmp_path):
    summary = run_sil(sil, trace, tmp_path / "raw.bin", "--duration", "60")
    messages, stats = decode_file(tmp_path / "raw.bin")
    readings = [m for m in messages if isinstance(m, Reading)]
    assert 5940 <= len(readings) <= 6060
    assert stats.crc_failures == 0 and stats.malformed == 0 and stats.bytes_skipped == 0
    assert set(stats.seq_gaps) == {0, 1, 2, 3, 4}
    assert all(gaps == 0 for gaps in stats.seq_gaps.values())
    assert all(1188 <= n <= 1212 for n in stats.readings_per_node.values())
    assert all(r.associated and r.valid and r.rssi_dbm < 0 for r in readings)
    assert {r.role for r in readings if r.node_id in (1, 2, 3, 4)} == {"reference"}
    assert {r.role for r in readings if r.node_id == 0} == {"target"}
    # HELLO first, then a STATUS every second whose counters match the stream.
    assert isinstance(messages[0], Hello) and messages[0].reason == HELLO_REASON_BOOT
    assert messages[0].channel == 6 and messages[0].baud == 115200
    statuses = [m for m in messages if isinstance(m, Status)]
    assert len(statuses) == 59
    assert [s.coord_ms for s in statuses[:3]] == [1000, 2000, 3000]
    assert all(n.missed == 0 and n.dropped == 0 for n in statuses[-1].nodes)
    assert summary["serial"]["frames"] == stats.frames_ok
    # Host receive stamps are monotonic, a little after the coordinator's clock.
    records = [r for r in read_raw_log(tmp_path / "raw.bin").records if r.kind == KIND_SERIAL]
    stamps = [r.t_s for r in records]
    assert stamps == sorted(stamps) and 0.0 < stamps[0] < 0.1 and stamps[-1] < 60.1
    assert max(len(r.payload) for r in records) <= 64  # USB full-speed packets


def test_sampling_is_drift_free_on_node_clocks(sil, trace, tmp_path):
    run_sil(sil, trace, tmp_path / "raw.bin", "--duration", "20")
    messages, _ = decode_file(tmp_path / "raw.bin")
    by_node: dict[int, list[Reading]] = {}
    for m in messages:
        if isinstance(m, Reading):
            by_node.setdefault(m.node_id, []).append(m)
    for rs in by_node.values():
        # node_ms - 50 * seq stays constant (to the 1 ms loop step): no accumulation.
        offsets = {r.node_ms - 50 * r.seq for r in rs}
        assert max(offsets) - min(offsets) <= 1


def test_serial_corruption_counted_exactly_and_neighbours_kept(sil, trace, tmp_path):
    clean_summary = run_sil(sil, trace, tmp_path / "clean.bin", "--duration", "60")
    summary = run_sil(sil, trace, tmp_path / "bad.bin", "--duration", "60",
                      "--serial-corrupt", "0.05")
    clean, _ = decode_file(tmp_path / "clean.bin")
    damaged, stats = decode_file(tmp_path / "bad.bin")
    corrupted = summary["serial"]["frames_corrupted"]
    assert corrupted > 200
    assert stats.crc_failures == corrupted
    assert stats.malformed == stats.unknown_type == stats.version_mismatch == 0
    # The two runs differ only on the line, so every frame that came through is
    # one the clean run has, in order, and exactly the damaged ones are missing.
    assert summary["serial"]["frames"] == clean_summary["serial"]["frames"]
    assert len(damaged) == len(clean) - corrupted
    it = iter(clean)
    assert all(any(m == c for c in it) for m in damaged)
    lost_readings = summary["serial"]["corrupted_by_type"]["reading"]
    assert sum(isinstance(m, Reading) for m in damaged) == \
        sum(isinstance(m, Reading) for m in clean) - lost_readings
    # Each lost reading is a sequence gap, except a node's very first or last one.
    assert 0 <= lost_readings - sum(stats.seq_gaps.values()) <= 2 * 5


def test_radio_faults_reboot_and_wap_loss_on_a_new_channel(sil, trace, tmp_path):
    summary = run_sil(sil, trace, tmp_path / "raw.bin", "--duration", "45", "--seed", "3",
                      "--radio-loss", "0.05", "--radio-dup", "0.02", "--node-reboot", "2@10",
                      "--wap-loss", "20:26:11", "--hello-request", "4")
    messages, stats = decode_file(tmp_path / "raw.bin")
    assert stats.crc_failures == 0
    assert summary["faults"]["node_reboots"] == 1 and summary["faults"]["wap_losses"] == 1
    assert summary["radio"]["lost_random"] > 0 and summary["radio"]["duplicated"] > 0
    per_node = summary["coordinator"]["per_node"]
    # Every sequence number the coordinator saw go missing shows up as a gap on the
    # CCU; duplicates were filtered before the serial link.
    for node, gaps in stats.seq_gaps.items():
        assert gaps == per_node[str(node)]["missed"]
    assert stats.seq_duplicates == {}
    assert sum(n["duplicates"] for n in per_node.values()) <= summary["radio"]["duplicated"]
    assert stats.seq_restarts == {2: 1}
    # Node 2 started counting again; its BOOT reading itself may have been sent
    # while the radio searched other channels for the WAP.
    node2 = [m for m in messages if isinstance(m, Reading) and m.node_id == 2]
    after = [r for r in node2 if r.coord_ms > 10_000]
    assert after[0].seq < 40 < node2[0].seq
    hellos = [m for m in messages if isinstance(m, Hello)]
    assert [h.reason for h in hellos] == [HELLO_REASON_BOOT, HELLO_REASON_REQUEST,
                                          HELLO_REASON_CHANNEL]
    assert hellos[-1].channel == 11 and summary["coordinator"]["channel"] == 11
    # During the outage nodes keep their schedule but flag the readings...
    outage = [m for m in messages if isinstance(m, Reading) and 22_000 < m.coord_ms < 25_000]
    assert outage and not any(r.associated or r.valid for r in outage)
    # ...and after it every node reports associated readings on the new channel.
    late = [m for m in messages if isinstance(m, Reading) and m.coord_ms > 40_000]
    assert {r.node_id for r in late if r.valid} == {0, 1, 2, 3, 4}


def test_several_targets(sil, tmp_path):
    trace = tmp_path / "trace.csv"
    subprocess.run([sys.executable, str(MAKE_TRACE), "--out", str(trace), "--seconds", "10",
                    "--targets", "3"], check=True, capture_output=True)
    run_sil(sil, trace, tmp_path / "raw.bin", "--duration", "10")
    messages, stats = decode_file(tmp_path / "raw.bin")
    roles = {m.node_id: m.role for m in messages if isinstance(m, Reading)}
    assert roles == {0: "target", 1: "reference", 2: "reference", 3: "reference",
                     4: "reference", 5: "target", 6: "target"}
    assert all(gaps == 0 for gaps in stats.seq_gaps.values())
    assert len(messages[-1].nodes if isinstance(messages[-1], Status) else
               [m for m in messages if isinstance(m, Status)][-1].nodes) == 7


def test_same_seed_same_bytes(sil, trace, tmp_path):
    args = ("--duration", "15", "--radio-loss", "0.1", "--serial-corrupt", "0.1", "--seed", "9")
    run_sil(sil, trace, tmp_path / "a.bin", *args)
    run_sil(sil, trace, tmp_path / "b.bin", *args)
    run_sil(sil, trace, tmp_path / "c.bin", *args[:-1], "10")
    a, b, c = ((tmp_path / f"{n}.bin").read_bytes() for n in "abc")
    assert a == b and a != c


def test_pty_serves_frames_and_answers_hello_request(sil, trace):
    proc = subprocess.Popen([str(sil), "--trace", str(trace), "--pty", "--duration", "4",
                             "--speed", "4", "--linger", "0.5"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("pty: "), line
        # Opening the port flushes what was buffered, so the first frame may be cut.
        decoder = FrameDecoder(start_synced=False)
        messages = []
        with serial.Serial(line.split(": ", 1)[1].strip(), 115200, timeout=0.05) as port:
            asked = False
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and proc.poll() is None:
                try:
                    messages += decoder.feed(port.read(4096))
                except serial.SerialException:  # the SIL closed its end: the run is over
                    break
                if not asked and any(isinstance(m, Reading) for m in messages):
                    port.write(encode_frame(HelloRequest()))
                    asked = True
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    reasons = [m.reason for m in messages if isinstance(m, Hello)]
    assert HELLO_REASON_REQUEST in reasons
    readings = [m for m in messages if isinstance(m, Reading)]
    assert 200 <= len(readings) <= 400 and decoder.stats.crc_failures == 0
    assert all(gaps == 0 for gaps in decoder.stats.seq_gaps.values())  # nothing lost in flight


@pytest.mark.parametrize("args, message", [
    (["--trace", "/nonexistent.csv", "--out", "x.bin"], "cannot open trace"),
    (["--trace", "TRACE", "--out", "x.bin", "--radio-loss", "2"], "probability"),
    (["--trace", "TRACE", "--out", "x.bin", "--wap-loss", "5:3"], "T0 < T1"),
    (["--trace", "TRACE"], "nothing to write"),
    (["--bogus"], "unknown option"),
])
def test_bad_arguments_give_one_line_errors(sil, trace, tmp_path, args, message):
    args = [str(trace) if a == "TRACE" else a for a in args]
    proc = subprocess.run([str(sil), *args], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and message in proc.stderr


def test_bad_trace_row_named(sil, tmp_path):
    trace = tmp_path / "t.csv"
    trace.write_text("t_s,node_id,rssi_dbm\n0.0,1,-50\n0.1,one,-50\n")
    proc = subprocess.run([str(sil), "--trace", str(trace), "--out", str(tmp_path / "x.bin")],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and ":3:" in proc.stderr


def test_help_documents_every_fault(sil):
    text = subprocess.run([str(sil), "--help"], capture_output=True, text=True).stdout
    for option in ("--radio-loss", "--node-reboot", "--wap-loss", "--serial-corrupt", "--seed",
                   "--pty", "--out", "--trace", "--attack", "--hello-flood"):
        assert option in text


def test_frames_per_type_in_summary_match_decoder(sil, trace, tmp_path):
    summary = run_sil(sil, trace, tmp_path / "raw.bin", "--duration", "5")
    messages, _ = decode_file(tmp_path / "raw.bin")
    kinds = Counter(type(m).__name__.lower() for m in messages)
    assert summary["serial"]["frames_by_type"] == {
        "reading": kinds["reading"], "hello": kinds["hello"], "status": kinds["status"],
        "other": 0}


def test_runs_on_the_simulators_traces(sil, tmp_path):
    pytest.importorskip("host.sim")
    session = tmp_path / "session"
    subprocess.run([sys.executable, "-m", "host.sim", "session", "--out", str(session),
                    "--minutes", "0.25", "--seed", "4"], check=True, capture_output=True,
                   cwd=ROOT)
    run_sil(sil, session / "traces.csv", tmp_path / "raw.bin", "--duration", "15")
    messages, stats = decode_file(tmp_path / "raw.bin")
    readings = [m for m in messages if isinstance(m, Reading)]
    assert len(readings) == pytest.approx(15 * 100, rel=0.01)
    assert stats.crc_failures == 0 and sum(stats.seq_gaps.values()) == 0
    assert all(-100 < r.rssi_dbm < 0 for r in readings if r.valid)
    # The simulator models failed reads (WiFi.RSSI() == 31): the node flags them.
    assert all(r.rssi_dbm == 31 and r.associated for r in readings if not r.valid)


@pytest.mark.parametrize("attack", ["spoof", "replay"])
def test_attacker_gets_no_reading_through_and_takes_none_away(sil, trace, tmp_path, attack):
    # A reboot in the run: replays of the old boot's packets must be refused too.
    args = ("--duration", "30", "--node-reboot", "2@10")
    clean = run_sil(sil, trace, tmp_path / "clean.bin", *args)
    attacked = run_sil(sil, trace, tmp_path / "attacked.bin", *args, "--attack", attack)
    assert attacked["attack"]["spoofed" if attack == "spoof" else "replayed"] > 5000
    assert attacked["attack"]["accepted_forgeries"] == 0
    assert attacked["coordinator"]["readings_forwarded"] == \
        clean["coordinator"]["readings_forwarded"]
    health = attacked["coordinator"]["health"]
    refused = health["unknown_mac"] + health["malformed"] + health["bad_tag"] + \
        health["replayed"] + health["stale"]
    assert refused == attacked["coordinator"]["rejected"] > 5000
    clean_messages, _ = decode_file(tmp_path / "clean.bin")
    messages, stats = decode_file(tmp_path / "attacked.bin")
    # Exactly the clean run's readings, arrival stamps included.
    assert Counter(m for m in messages if isinstance(m, Reading)) == \
        Counter(m for m in clean_messages if isinstance(m, Reading))
    assert [m for m in messages if isinstance(m, Status)][-1].rejected > 5000
    # HEALTH (type 0x04) follows each STATUS once something was refused, and the
    # host decodes it: its last counts are the coordinator's own.
    reports = [m for m in messages if isinstance(m, Health)]
    assert len(reports) == attacked["serial"]["frames_by_type"]["other"] >= 25
    assert stats.unknown_type == 0
    last = reports[-1]
    assert last.unknown_mac + last.malformed + last.bad_tag + last.replayed + last.stale \
        == [m for m in messages if isinstance(m, Status)][-1].rejected
    assert stats.crc_failures == stats.malformed == 0


def test_hello_request_flood_costs_no_readings(sil, trace, tmp_path):
    run_sil(sil, trace, tmp_path / "clean.bin", "--duration", "20")
    summary = run_sil(sil, trace, tmp_path / "raw.bin", "--duration", "20",
                      "--hello-flood", "8:18")
    clean, _ = decode_file(tmp_path / "clean.bin")
    messages, _ = decode_file(tmp_path / "raw.bin")
    assert summary["faults"]["hello_requests"] > 15_000  # the line's rate, 10 s
    # Every reading still comes through: the same ones as without the flood.
    assert [m for m in messages if isinstance(m, Reading)] == \
        [m for m in clean if isinstance(m, Reading)]
    hellos = [m for m in messages if isinstance(m, Hello) and m.reason == HELLO_REASON_REQUEST]
    assert 19 <= len(hellos) <= 22  # one per 500 ms
    assert summary["coordinator"]["serial_overflows"] == 0


def test_stalled_coordinator_counts_ring_overflows(sil, trace, tmp_path):
    summary = run_sil(sil, trace, tmp_path / "raw.bin", "--duration", "10",
                      "--coord-stall", "5:6")
    messages, stats = decode_file(tmp_path / "raw.bin")
    overflows = summary["coordinator"]["ring_overflows"]
    # 1 s at 100 frames/s into a 32-slot ring: the rest overflow, counted, nothing blocks.
    assert 60 <= overflows <= 72
    assert [m for m in messages if isinstance(m, Status)][-1].ring_overflows == overflows
    assert sum(stats.seq_gaps.values()) == overflows
    assert stats.crc_failures == 0


def test_too_slow_a_line_drops_whole_frames_and_counts_them(sil, trace, tmp_path):
    summary = run_sil(sil, trace, tmp_path / "raw.bin", "--duration", "10", "--baud", "9600")
    messages, stats = decode_file(tmp_path / "raw.bin")
    per_node = summary["coordinator"]["per_node"]
    dropped = sum(n["dropped"] for n in per_node.values())
    assert dropped > 200 and summary["coordinator"]["serial_overflows"] >= dropped
    # Frames are queued whole or not at all: the stream stays intact.
    assert stats.crc_failures == stats.malformed == 0
    decoded = Counter(m.node_id for m in messages if isinstance(m, Reading))
    for node, counts in per_node.items():
        assert counts["forwarded"] + counts["dropped"] == counts["received"]
        # What is still queued behind the slow line at the end is not on the wire yet.
        assert counts["forwarded"] - 120 <= decoded[int(node)] <= counts["forwarded"]
        assert stats.seq_gaps[int(node)] <= counts["dropped"]
