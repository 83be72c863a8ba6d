"""Writes that cannot lose what was there: rebuild writes ticks.csv beside and renames,
and will not replace rows with none; on a full disk (a real 96 KiB tmpfs, where the
test may mount one) the recorder keeps what it wrote, names the file, sets
`stopped_by` and exits 1 as docs/recording.md says, and host.infer --out says which
file in one line."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from host.collect.__main__ import main as collect_main
from host.core.session import TickTable, write_ticks
from host.link.rawlog import RawLogWriter, read_raw_log

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "host" / "data" / "demo"


def _demo_copy(tmp_path: Path) -> Path:
    d = tmp_path / "demo"
    shutil.copytree(DEMO, d)
    return d


def test_rebuild_will_not_replace_rows_with_none(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    d = _demo_copy(tmp_path)
    (d / "camera.csv").unlink()
    records = read_raw_log(DEMO / "raw.bin").records[:3]  # 20 ms of data: no whole tick
    (d / "raw.bin").unlink()
    with RawLogWriter(d / "raw.bin") as log:
        for r in records:
            log._write(r.t_s, r.kind, r.payload)
    before = (d / "ticks.csv").read_bytes()
    assert collect_main(["rebuild", str(d)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rebuild derived 0 ticks" in err[0] and "1800 rows" in err[0]
    assert (d / "ticks.csv").read_bytes() == before
    assert not list(d.glob(".*.tmp"))


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 96 KiB tmpfs (root only; skipped elsewhere)."""
    where = tmp_path / "disk"
    where.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(where)],
                             capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def _fill(where: Path) -> None:
    with open(where / "filler", "wb", buffering=0) as f:
        try:
            while True:
                f.write(b"\0" * 4096)
        except OSError:
            pass


def test_write_ticks_on_a_full_disk_leaves_the_old_file(small_disk: Path) -> None:
    old = TickTable(t_s=np.arange(10) * 0.05, node_ids=(0,),
                    rssi_dbm=np.full((10, 1), -50, np.float32),
                    age_s=np.zeros((10, 1), np.float32), distance_m=np.ones(10),
                    x_m=np.ones(10), y_m=np.ones(10))
    write_ticks(small_disk / "ticks.csv", old)
    before = (small_disk / "ticks.csv").read_bytes()
    _fill(small_disk)
    n = 20_000
    bigger = TickTable(t_s=np.arange(n) * 0.05, node_ids=(0,),
                       rssi_dbm=np.full((n, 1), -50, np.float32),
                       age_s=np.zeros((n, 1), np.float32), distance_m=np.ones(n),
                       x_m=np.ones(n), y_m=np.ones(n))
    with pytest.raises(OSError):
        write_ticks(small_disk / "ticks.csv", bigger)
    assert (small_disk / "ticks.csv").read_bytes() == before
    assert not list(small_disk.glob(".*.tmp"))


@pytest.mark.slow  # a recorder process
def test_the_recorder_on_a_full_disk(small_disk: Path) -> None:
    out = small_disk / "s"
    proc = subprocess.run([sys.executable, "-m", "host.collect", "record", "--port",
                           str(DEMO / "raw.bin"), "--speed", "max", "--out", str(out),
                           "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 1, proc.stderr  # docs/recording.md: raw.bin write failed
    assert "Traceback" not in proc.stderr
    assert f"{out / 'raw.bin'}: write failed (No space left on device)" in proc.stderr
    meta = json.loads((out / "session.json").read_text())
    assert meta["extra"]["stopped_by"] == "raw.bin write failed"
    kept = read_raw_log(out / "raw.bin")
    assert len(kept.records) > 100 and not kept.skips  # what it wrote, whole
    original = read_raw_log(DEMO / "raw.bin").records
    assert [r.payload for r in kept.records[1:50]] == [r.payload for r in original[:49]]


@pytest.mark.slow  # a host.infer process
def test_infer_out_on_a_full_disk_is_one_line(small_disk: Path) -> None:
    _fill(small_disk)
    out = small_disk / "estimates.csv"
    proc = subprocess.run([sys.executable, "-m", "host.infer", "--fast", "--quiet", "--out",
                           str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("host.infer: error: ") and str(out) in last, last
