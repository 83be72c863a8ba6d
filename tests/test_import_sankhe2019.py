"""The authors' three released sessions import row for row (RSSI negated, cm -> m)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from host.core.sankhe2019 import read_sankhe2019_csv
from host.core.session import SessionError, load_session

ROOT = Path(__file__).resolve().parents[1]
DATASET = ROOT.parent / "shared" / "datasets" / "sankhe2019"
SESSIONS = {"31-05_2_sorted.csv": 3796, "31-05_3_sorted.csv": 9853, "pos1_sorted.csv": 14070}
# The data set README's median row intervals (from the authors' own `dt` column).
ROW_INTERVALS_S = {"31-05_2_sorted.csv": 0.12, "31-05_3_sorted.csv": 0.12, "pos1_sorted.csv": 1.05}


def needs_dataset() -> None:
    if not DATASET.is_dir():
        pytest.skip(f"the authors' data is not at {DATASET} (only tests and reports use it)")


@pytest.mark.slow
@pytest.mark.parametrize("name,rows", sorted(SESSIONS.items()))
def test_every_row_keeps_its_rssi_and_distance(tmp_path, name, rows):
    needs_dataset()
    source = DATASET / name
    out = tmp_path / name.removesuffix(".csv")
    run = subprocess.run([sys.executable, "-m", "host.collect", "import-sankhe2019",
                          str(source), "--out", str(out)], cwd=ROOT, capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr
    assert f"{rows} rows" in run.stdout
    with open(source, newline="") as f:
        original = list(csv.DictReader(f))
    session = load_session(out)
    ticks = session.ticks
    assert len(ticks) == len(original) == rows
    assert session.meta.source == "import:sankhe2019"
    assert ticks.node_ids == (0, 1, 2, 3, 4)
    expected_rssi = -np.array([[float(r[f"rssi_{i}"]) for i in range(5)] for r in original])
    assert np.array_equal(ticks.rssi_dbm, expected_rssi.astype(np.float32))
    assert (ticks.rssi_dbm < 0).all()  # dBm, negative, as everywhere in our code
    expected_m = np.array([float(r["distance"]) for r in original]) / 100.0
    assert np.allclose(ticks.distance_m, expected_m, atol=5e-5)  # ticks.csv keeps 0.1 mm
    assert np.all(np.diff(ticks.t_s) >= 0)
    assert session.meta.tick_s == pytest.approx(ROW_INTERVALS_S[name], abs=0.005)


def test_a_file_of_another_shape_is_refused(tmp_path):
    bad = tmp_path / "other.csv"
    bad.write_text("a,b,c\n1,2,3\n")
    run = subprocess.run([sys.executable, "-m", "host.collect", "import-sankhe2019", str(bad),
                          "--out", str(tmp_path / "s")], cwd=ROOT, capture_output=True,
                         text=True)
    assert run.returncode == 2 and run.stderr.startswith("host.collect: error: ")
    assert "not a sankhe2019" in run.stderr and not (tmp_path / "s").exists()
    with pytest.raises(SessionError):
        read_sankhe2019_csv(bad)


@pytest.mark.slow
def test_the_whole_folder_imports_in_one_command(tmp_path):
    needs_dataset()
    run = subprocess.run([sys.executable, "-m", "host.collect", "import-sankhe2019",
                          str(DATASET), "--out", str(tmp_path)], cwd=ROOT, capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr
    for name, rows in SESSIONS.items():
        assert len(load_session(tmp_path / name.removesuffix(".csv")).ticks) == rows
