"""Issue 25's hostile files through the tools a reviewer runs on them (dump, rebuild,
--replay, train, evaluate), one table per class: what used to crash with a traceback,
what used to hang, what used to give a silently wrong result. Each case ends in one
line naming the file (exit 2), or in a run that finishes and says what it repaired or
skipped (exit 0); either way the files given are left as they were and, for rebuild,
no table is replaced by a poorer one.

The readers' own tables (test_rawlog_hostile, test_budgets, test_bad_input,
test_physics_gates, test_onnx_model) hold the kinds of damage in detail; this file
holds the tools' end of them, so a regression in how a tool reacts cannot hide
behind a reader that still refuses."""

from __future__ import annotations

import hashlib
import json
import shutil
import struct
import subprocess
import sys
import zlib
from collections.abc import Callable
from pathlib import Path

import pytest

from host.core.session import SessionMeta, load_session
from host.link.rawlog import KIND_SERIAL, RECORD_MARK, RawLogWriter, read_raw_log

pytestmark = pytest.mark.slow  # a tool process per case

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "host" / "data" / "demo"
SECONDS = 6.0  # of the demo recording: enough for the tools, quick to replay
TOOL_TIMEOUT_S = 60  # a case that used to hang ran past 90 s; every one now takes seconds


def _forged_header(length: int, t_s: float = 1.0) -> bytes:
    """A CRC-valid raw.bin record header (no payload after it) claiming `length` bytes."""
    head = RECORD_MARK + struct.pack("<IdB", length, t_s, KIND_SERIAL)
    return head + struct.pack("<I", zlib.crc32(head))


def _recording(where: Path, edit: Callable[[list[tuple[float, int, bytes]]], None] | None
               = None, insert: bytes = b"") -> Path:
    """The demo recording's first SECONDS (session.json and raw.bin, rebuilt ticks.csv
    left out), records edited by `edit`, `insert` written after the first 50 records."""
    where.mkdir(parents=True)
    shutil.copy(DEMO / "session.json", where / "session.json")
    records = [(r.t_s, r.kind, r.payload) for r in read_raw_log(DEMO / "raw.bin").records
               if r.t_s < SECONDS]
    if edit is not None:
        edit(records)
    with RawLogWriter(where / "raw.bin") as log:
        for k, (t_s, kind, payload) in enumerate(records):
            if k == 50 and insert:
                log._os_write(insert)  # noqa: SLF001 - bytes no writer would produce
            log._write(t_s, kind, payload)  # noqa: SLF001
    return where


def _late_record(records: list[tuple[float, int, bytes]]) -> None:
    t_s, kind, payload = records[60]
    records.insert(61, (9e6, kind, payload))  # CRC-valid, 104 days in


def _digests(directory: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.iterdir()) if p.is_file()}


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=TOOL_TIMEOUT_S)


TOOLS = {  # name: argv after `python -m`, RECORDING standing for the recording
    "dump": ["host.collect", "dump", "RECORDING", "--summary"],
    "rebuild": ["host.collect", "rebuild", "RECORDING"],
    "replay": ["host.infer", "--replay", "RECORDING", "--speed", "max", "--quiet"],
}

RAW_CASES = {  # name: (how the recording is made, what the tools must say on stderr/stdout)
    # was a traceback (_ArrayMemoryError sizing 104 days of ticks)
    "a CRC-valid record at t = 9e6 s": (lambda d: _recording(d, _late_record),
                                        "time 9000000.0 out of range"),
    # was a hang (every resync step checksummed 15 MiB)
    "40 000 headers each claiming 15 MiB": (lambda d: _recording(
        d, insert=_forged_header(15 << 20) * 40_000), "length 15728640 too large"),
    # was silently wrong (the rest dropped as a "torn tail")
    "a mid-file header claiming 1 MiB": (lambda d: _recording(
        d, insert=_forged_header(1 << 20)), "length 1048576 too large"),
}


@pytest.mark.parametrize("tool", list(TOOLS))
@pytest.mark.parametrize("case", list(RAW_CASES))
def test_a_hostile_raw_bin_through_each_tool(tmp_path: Path, case: str, tool: str) -> None:
    make, said = RAW_CASES[case]
    rec = make(tmp_path / "rec")
    raw_before = (rec / "raw.bin").read_bytes()
    proc = _run(*[str(rec) if a == "RECORDING" else a for a in TOOLS[tool]])
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and said in proc.stdout + proc.stderr
    assert (rec / "raw.bin").read_bytes() == raw_before  # nothing recorded is lost
    if tool == "rebuild":  # every tick of the good records, none of 104 days
        ticks = load_session(rec).ticks
        tick_s = SessionMeta.from_dict(json.loads((rec / "session.json").read_text())).tick_s
        assert SECONDS / tick_s - 5 <= len(ticks) <= SECONDS / tick_s + 1
    if tool == "replay":
        estimates = int(proc.stdout.split(" estimates")[0].rsplit(", ", 1)[-1])
        assert estimates > 0  # the records after the damage were replayed


def _edit_ticks(good: Path, tmp_path: Path, edit: Callable[[list[list[str]]], None]) -> Path:
    d = tmp_path / "s"
    shutil.copytree(good, d)
    lines = (d / "ticks.csv").read_text().splitlines()
    rows = [line.split(",") for line in lines[1:]]
    edit(rows)
    (d / "ticks.csv").write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n")
    return d


def _mixed_intervals(rows: list[list[str]]) -> None:
    t = 0.0
    for k, row in enumerate(rows):  # 0.05 s and 0.45 s steps in turn: two rates mixed
        row[0] = repr(round(t, 6))
        t += 0.05 if k % 2 else 0.45


def _negative_distance(rows: list[list[str]]) -> None:
    rows[99][-3] = "-1.5"


TICKS_CASES = {  # name: (edit of the demo's ticks.csv rows, the line and what it says)
    "mixed intervals": (_mixed_intervals, "ticks.csv:3: t_s steps 0.45 s from the row "
                                          "before, not one tick"),
    "a negative distance": (_negative_distance, "ticks.csv:101: distance_m -1.5 is not a "
                                                "distance"),
}


@pytest.mark.parametrize("tool", ["host.train", "host.evaluate"])
@pytest.mark.parametrize("case", list(TICKS_CASES))
def test_a_hostile_ticks_csv_is_refused_by_train_and_evaluate(tmp_path: Path, case: str,
                                                              tool: str) -> None:
    """Were silently wrong: trained and scored exactly like the clean file."""
    edit, said = TICKS_CASES[case]
    d = _edit_ticks(DEMO, tmp_path, edit)
    before = _digests(d)
    extra = ["--out", str(tmp_path / "run")] if tool == "host.train" \
        else ["--onnx", "models/lstm.onnx"]
    proc = _run(tool, "--data", str(d), *extra)
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"{tool}: error: {d}/") and said in err[0], err
    assert _digests(d) == before and not (tmp_path / "run").exists()
