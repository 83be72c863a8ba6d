"""The authors' three released sessions import row for row (RSSI negated, cm -> m)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from host.core.camera_file import read_camera
from host.core.sankhe2019 import read_sankhe2019_csv
from host.core.session import SessionError, load_session

ROOT = Path(__file__).resolve().parents[1]
DATASET = ROOT.parent / "shared" / "datasets" / "sankhe2019"
SESSIONS = {"31-05_2_sorted.csv": 3796, "31-05_3_sorted.csv": 9853, "pos1_sorted.csv": 14070}
# The data set README's median row intervals (from the authors' own `dt` column).
ROW_INTERVALS_S = {"31-05_2_sorted.csv": 0.12, "31-05_3_sorted.csv": 0.12, "pos1_sorted.csv": 1.05}
# Their T and dt are not the rows' times: rows are spaced at the true mean kept-row step,
# from the authors' raw logs (data set README).
MEAN_STEPS_S = {"31-05_2_sorted.csv": 0.220, "31-05_3_sorted.csv": 0.216, "pos1_sorted.csv": 1.28}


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
    assert np.allclose(np.diff(ticks.t_s), MEAN_STEPS_S[name], atol=1e-4)
    assert session.meta.approximate_times and "approximate times" in run.stdout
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


# --- the authors' raw (unsorted) logs: files built here in their format ---------------

RAW_HEADER = "x,y,angle,ID,dt,T,obj0,rssi0,obj1,rssi1,obj2,rssi2,obj3,rssi3,obj4,rssi4"


def raw_row(x, y, angle, t, pairs, dt=0.13, row_id=1):
    """One log row; `pairs` is [(node id, |RSSI|), ...] in the slot order given."""
    return ",".join(str(v) for v in [x, y, angle, row_id, dt, t, *(v for p in pairs for v in p)])


def good_pairs(k):
    """Node i at -(50 + i + k) dBm, slots in an order that moves with k."""
    order = np.roll(np.arange(5), k)
    return [(int(i), 50 + int(i) + k) for i in order]


def write_raw_log(path):
    lines = [RAW_HEADER]
    # Run 1 (lines 2-10): six usable rows, one of each corruption between them.
    for k in range(3):
        lines.append(raw_row(10 * k, -20.0, 90.0 + k, 0.2 * k, good_pairs(k)))
    lines.append(raw_row(0, 0, 0, 0.7, [(0, 50), (1, 51), (2, 52), (3, 53), (-4, 54)]))  # ids
    lines.append(raw_row(0, 0, 0, 0.8, [(0, 50), (1, -388), (2, 52), (3, 53), (4, 54)]))  # RSSI
    lines.append(raw_row(999, 0, 0, 0.9, good_pairs(0)))  # the camera lost the robot
    for k in range(3, 6):
        lines.append(raw_row(10 * k, -20.0, 90.0 + k, 0.2 * k + 0.5, good_pairs(k)))
    # Run 2 (lines 11-15): T starts again; four usable rows and a repeated id.
    for k in range(4):
        lines.append(raw_row(100.0, 37.6 + 10 * k, -45.0, 0.5 * k, good_pairs(k)))
    lines.append(raw_row(100.0, 37.6, -45.0, 2.1, [(0, 50), (0, 51), (2, 52), (3, 53), (4, 5)]))
    # Run 3 (lines 16-17): a single usable row and an RSSI of 0: no session.
    lines.append(raw_row(5, 5, 5, 0.1, good_pairs(1)))
    lines.append(raw_row(5, 5, 5, 0.2, [(0, 0), (1, 51), (2, 52), (3, 53), (4, 54)]))
    path.write_text("\n".join(lines) + "\n")


def import_cli(*args):
    return subprocess.run([sys.executable, "-m", "host.collect", "import-sankhe2019",
                           *map(str, args)], cwd=ROOT, capture_output=True, text=True)


def test_a_raw_log_splits_at_restarts_and_counts_the_rows_it_refuses(tmp_path):
    log = tmp_path / "day1.csv"
    write_raw_log(log)
    run = import_cli(log, "--out", tmp_path / "s")
    assert run.returncode == 0, run.stderr
    assert ("16 rows read, 10 kept, 6 refused (2 an RSSI <= 0, 1 in a run of increasing T "
            "with fewer than 2 usable rows, 2 obj ids not a permutation of 0-4, "
            "1 x or y >= 999)") in run.stdout
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["run1", "run2"]
    first, second = load_session(tmp_path / "s" / "run1"), load_session(tmp_path / "s" / "run2")
    assert len(first.ticks) == 6 and len(second.ticks) == 4
    assert first.meta.extra["lines"] == [2, 10] and second.meta.extra["lines"] == [11, 15]
    assert not first.meta.approximate_times
    # Times are the log's own, from each run's first usable row.
    assert np.allclose(first.ticks.t_s, [0.0, 0.2, 0.4, 1.1, 1.3, 1.5])
    assert np.allclose(second.ticks.t_s, [0.0, 0.5, 1.0, 1.5])
    # Slots in any order: each RSSI lands in its node's column.
    for k in range(4):
        assert list(second.ticks.rssi_dbm[k]) == [-(50 + i + k) for i in range(5)]
    # Distance from the default router (0, 137.6) cm: run 2 stands 100 cm across from it
    # and 100, 90, 80, 70 cm below.
    assert np.allclose(second.ticks.distance_m, np.hypot(1.0, [1.0, 0.9, 0.8, 0.7]),
                       atol=5e-5)
    assert np.allclose(first.ticks.x_m, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    # The heading travels in camera.csv.
    camera = read_camera(tmp_path / "s" / "run1" / "camera.csv")
    assert [c.heading_deg for c in camera] == [90.0, 91.0, 92.0, 93.0, 94.0, 95.0]
    assert [c.t_s for c in camera] == pytest.approx(list(first.ticks.t_s))


def test_a_raw_log_measures_distance_from_the_router_given(tmp_path):
    log = tmp_path / "one.csv"
    log.write_text("\n".join([RAW_HEADER] + [raw_row(30.0, 40.0, 0.0, 0.1 * k, good_pairs(k))
                                             for k in range(3)]) + "\n")
    run = import_cli(log, "--out", tmp_path / "s", "--router", "0,0")
    assert run.returncode == 0, run.stderr
    assert "3 rows read, 3 kept, 0 refused" in run.stdout
    session = load_session(tmp_path / "s")  # one run: the directory itself
    assert np.allclose(session.ticks.distance_m, 0.5, atol=5e-5)
    assert session.meta.wap.x_m == 0.0 and session.meta.wap.y_m == 0.0


@pytest.mark.parametrize("line,reason", [
    ("abc,0,0,1,0.1,0.3," + ",".join(f"{i},{50 + i}" for i in range(5)), "x 'abc' is not a number"),
    ("0,0,0,1,0.1,0.3," + ",".join(f"{i},{200 + i}" for i in range(5)), "RSSI 204 is not an RSSI"),
    ("0,0,0,1,0.1,0.3,0,50", "8 fields, expected 16"),
])
def test_a_malformed_raw_log_is_refused_in_one_line_naming_the_line(tmp_path, line, reason):
    log = tmp_path / "bad.csv"
    log.write_text("\n".join([RAW_HEADER, raw_row(0, 0, 0, 0.1, good_pairs(0)),
                              raw_row(0, 0, 0, 0.2, good_pairs(1)), line]) + "\n")
    run = import_cli(log, "--out", tmp_path / "s")
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "Traceback" not in run.stderr
    assert f"{log}:4: {reason}" in run.stderr
    assert not (tmp_path / "s").exists()


def test_a_raw_log_without_two_usable_rows_in_a_run_is_refused(tmp_path):
    log = tmp_path / "short.csv"
    log.write_text("\n".join([RAW_HEADER, raw_row(999, 0, 0, 0.1, good_pairs(0)),
                              raw_row(0, 0, 0, 0.0, good_pairs(0))]) + "\n")
    run = import_cli(log, "--out", tmp_path / "s")
    assert run.returncode == 2 and "no run of increasing T with two usable rows" in run.stderr


def sorted_file(path, rows):
    """A sorted_data file of `rows` rows: every third without dt/T, as theirs has gaps."""
    lines = [",distance,dt,T,rssi_0,rssi_1,rssi_2,rssi_3,rssi_4"]
    for k in range(rows):
        dt, t = ("", "") if k % 3 == 2 else ("0.1", f"{0.1 * k:.1f}")
        lines.append(f"{k},{150 + k},{dt},{t},60,55,63,61,57")
    path.write_text("\n".join(lines) + "\n")


def test_a_sorted_file_spaces_its_rows_at_the_interval_given_or_estimated(tmp_path):
    source = tmp_path / "mine_sorted.csv"
    sorted_file(source, 30)
    run = import_cli(source, "--out", tmp_path / "a", "--row-interval", "0.25")
    assert run.returncode == 0, run.stderr
    given = load_session(tmp_path / "a")
    assert np.allclose(given.ticks.t_s, 0.25 * np.arange(30))
    assert given.meta.approximate_times and given.meta.extra["row_interval_s"] == 0.25
    # No raw log known for it: the logged mean dt (0.1 s) over the share of rows with one
    # (20 of 30), the original rows' step stretched by those dropped.
    run = import_cli(source, "--out", tmp_path / "b")
    assert run.returncode == 0, run.stderr
    estimated = load_session(tmp_path / "b")
    assert estimated.meta.extra["row_interval_s"] == pytest.approx(0.15)
    assert "estimated" in estimated.meta.extra["row_interval_source"]
    bad = import_cli(source, "--out", tmp_path / "c", "--row-interval", "0")
    assert bad.returncode == 2 and "is not a positive number" in bad.stderr
