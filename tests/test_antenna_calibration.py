"""The per-mount antenna calibration: `host.collect spin` records and fits, `fit-antenna`
fits a recorded stretch, `host.infer --antenna` uses the file; bad input exits 2."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from host.collect.__main__ import main as collect_main
from host.core.camera_file import CameraSample, write_camera
from host.core.session import load_session, write_ticks
from host.estimation.antenna import HeadingPattern, read_antenna_file
from host.infer.__main__ import main as infer_main

DEMO = Path(__file__).resolve().parents[1] / "host" / "data" / "demo"
PATTERN = HeadingPattern(np.array([2.0, -1.5, 1.0, 0.5]), np.zeros((4, 4)))


def _spin_session(tmp_path: Path, turns: float = 2.0) -> Path:
    """The demo session with its target column replaced by a spin in place: level +
    PATTERN(steady heading) + noise, the distance constant."""
    out = tmp_path / "spin"
    shutil.copytree(DEMO, out)
    table = load_session(out).ticks
    t = table.t_s
    heading = 360.0 * turns * (t - t[0]) / (t[-1] - t[0])
    rssi = table.rssi_dbm.copy()
    noise = np.random.default_rng(4).normal(0, 1.0, len(t))
    rssi[:, table.column(0)] = (-52 + PATTERN.gain_db(heading) + noise).astype(np.float32)
    write_ticks(out / "ticks.csv", replace(table, rssi_dbm=rssi,
                                           distance_m=np.full(len(t), 1.7)))
    (out / "raw.bin").unlink()  # ticks.csv is the session now
    return out


def test_fit_antenna_recovers_a_spin_and_says_how_well(tmp_path, capsys):
    session = _spin_session(tmp_path)
    assert collect_main(["fit-antenna", str(session), "--spin", "--turns", "2"]) == 0
    printed = capsys.readouterr().out
    assert "peak to peak" in printed and "R²" in printed and "steady turn" in printed
    pattern = read_antenna_file(session / "antenna.json")
    assert abs(pattern.peak_to_peak_db() - PATTERN.peak_to_peak_db()) < 0.5
    raw = json.loads((session / "antenna.json").read_text())
    assert raw["r2"] > 0.7 and raw["target"] == 0 and raw["heading_span_deg"] > 359


def test_a_heading_file_gives_the_heading(tmp_path):
    session = _spin_session(tmp_path, turns=3.0)
    t = load_session(session).ticks.t_s
    lines = [json.dumps({"t_s": float(x), "target": 0,
                         "heading_deg": float(360 * 3 * (x - t[0]) / (t[-1] - t[0]) % 360)})
             for x in t[::10]]
    headings = tmp_path / "h.jsonl"
    headings.write_text("\n".join(lines) + "\n")
    out = tmp_path / "a.json"
    assert collect_main(["fit-antenna", str(session), "--spin", "--heading-from",
                         str(headings), "--out", str(out)]) == 0
    assert abs(read_antenna_file(out).peak_to_peak_db() - PATTERN.peak_to_peak_db()) < 0.5


def test_the_cameras_marker_gives_the_heading(tmp_path, capsys):
    session = _spin_session(tmp_path, turns=2.5)
    t = load_session(session).ticks.t_s
    turned = 360.0 * 2.5 * (t - t[0]) / (t[-1] - t[0])
    write_camera(session / "camera.csv", [
        CameraSample(float(x), 0.5, 0.2, 1.0, float(h % 360.0), 7, "marker")
        for x, h in zip(t[::4], turned[::4], strict=True)])
    assert collect_main(["fit-antenna", str(session), "--spin"]) == 0
    assert "heading from the camera's marker" in capsys.readouterr().out
    pattern = read_antenna_file(session / "antenna.json")
    assert abs(pattern.peak_to_peak_db() - PATTERN.peak_to_peak_db()) < 0.5


def test_too_little_turning_is_refused_in_one_line(tmp_path, capsys):
    session = _spin_session(tmp_path)
    assert collect_main(["fit-antenna", str(session), "--spin", "--turns", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "cover only 180°" in err and "Traceback" not in err
    assert not (session / "antenna.json").exists()


def test_spin_records_fits_and_infer_uses_the_file(tmp_path, capsys):
    out = tmp_path / "spin"
    assert collect_main(["spin", "--port", str(DEMO / "raw.bin"), "--speed", "max",
                         "--out", str(out), "--quiet"]) == 0
    assert "wrote" in capsys.readouterr().out
    antenna = out / "antenna.json"
    assert read_antenna_file(antenna).order == 2
    assert infer_main(["--replay", str(out), "--fast", "--quiet", "--antenna",
                       str(antenna)]) == 0
    assert "antenna pattern from" in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [
    ("{", "not a JSON antenna file"),
    ('{"format": "other"}', "not an antenna file"),
    ('{"format": "wifi-distance antenna pattern", "coefficients_db": [1, 2, 3]}',
     "even number"),
])
def test_bad_antenna_files_exit_2_naming_the_file(tmp_path, capsys, text, message):
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    assert infer_main(["--replay", str(DEMO), "--fast", "--quiet", "--antenna",
                       str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and message in err and "Traceback" not in err
