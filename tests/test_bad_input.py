"""Bad input at every file boundary: a one-line error naming FILE[:LINE], exit 2 through
the tools, never a traceback and never a silently wrong result. One table per reader."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from support.sessions import write_synthetic_session

from host.collect.__main__ import main as collect_main
from host.core.camera_file import read_camera
from host.core.sankhe2019 import EXPECTED_COLUMNS, read_sankhe2019_csv
from host.core.session import SessionError, load_session, read_meta
from host.evaluate.__main__ import main as evaluate_main
from host.link.rawlog import RawLogWriter
from host.train.__main__ import main as train_main


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_session(tmp_path_factory.mktemp("good") / "day1", n_ticks=120)


def _copy(good: Path, tmp_path: Path) -> Path:
    d = tmp_path / "s"
    shutil.copytree(good, d)
    return d


def _one_line(capsys: pytest.CaptureFixture[str], prefix: str, where: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(prefix) and where in err and "Traceback" not in err, err
    return err


META_CASES = {
    "tick_s string": lambda m: {**m, "tick_s": "abc"},
    "tick_s zero": lambda m: {**m, "tick_s": 0},
    "tick_s NaN": lambda m: {**m, "tick_s": float("nan")},
    "tick_s negative": lambda m: {**m, "tick_s": -0.05},
    "schema_version string": lambda m: {**m, "schema_version": "1"},
    "top-level list": lambda m: [m],
    "unknown role": lambda m: {**m, "nodes": m["nodes"][:-1] + [
        {**m["nodes"][-1], "role": "anchor"}]},
    "duplicate node ids": lambda m: {**m, "nodes": m["nodes"] + [m["nodes"][1]]},
    "node id a string": lambda m: {**m, "nodes": [{**m["nodes"][0], "node_id": "0"}]
                                    + m["nodes"][1:]},
    "wap not a point": lambda m: {**m, "wap": [0, 1]},
    "nodes missing": lambda m: {k: v for k, v in m.items() if k != "nodes"},
    "extra a list": lambda m: {**m, "extra": []},
}


@pytest.mark.parametrize("case", [*META_CASES, "non-UTF-8", "bad JSON"])
def test_bad_session_json(good: Path, tmp_path: Path, case: str,
                          capsys: pytest.CaptureFixture[str]) -> None:
    d = _copy(good, tmp_path)
    path = d / "session.json"
    if case == "non-UTF-8":
        path.write_bytes(b'{"name": "\xff\xfe"}')
    elif case == "bad JSON":
        path.write_text('{\n  "name": "x",\n  oops\n}')
    else:
        path.write_text(json.dumps(META_CASES[case](json.loads(path.read_text()))))
    with pytest.raises(SessionError) as info:
        read_meta(d)
    assert str(path) in str(info.value)
    if case == "bad JSON":
        assert f"{path}:3:" in str(info.value)
    assert train_main(["--data", str(d), "--out",
                       str(tmp_path / "run")]) == 2
    _one_line(capsys, "host.train: error: ", str(path))
    assert not (tmp_path / "run").exists()


def _ticks_lines(good: Path) -> list[str]:
    return (good / "ticks.csv").read_text().splitlines()


def _set_field(line: str, column: int, value: str) -> str:
    fields = line.split(",")
    fields[column] = value
    return ",".join(fields)


TICKS_CASES = {
    # name: (edit of the lines, the line the error must name)
    "RSSI +31 (failure value)": (lambda ls: ls[:10] + [_set_field(ls[10], 1, "31")]
                                 + ls[11:], 11),
    "RSSI 1e30": (lambda ls: ls[:20] + [_set_field(ls[20], 2, "1e30")] + ls[21:], 21),
    "RSSI 0": (lambda ls: ls[:20] + [_set_field(ls[20], 3, "0")] + ls[21:], 21),
    "RSSI inf": (lambda ls: ls[:20] + [_set_field(ls[20], 3, "inf")] + ls[21:], 21),
    "t_s NaN": (lambda ls: ls[:5] + [_set_field(ls[5], 0, "nan")] + ls[6:], 6),
    "t_s empty": (lambda ls: ls[:5] + [_set_field(ls[5], 0, "")] + ls[6:], 6),
    "t_s shuffled": (lambda ls: ls[:7] + [ls[8], ls[7]] + ls[9:], 9),
    "not a number": (lambda ls: ls[:3] + [_set_field(ls[3], 4, "hello")] + ls[4:], 4),
    "short row": (lambda ls: ls[:30] + [ls[30].rsplit(",", 2)[0]] + ls[31:], 31),
    "line over 128 KiB": (lambda ls: ls[:4] + [_set_field(ls[4], 1, "9" * 140_000)]
                          + ls[5:], 5),
    "negative age": (lambda ls: ls[:9] + [_set_field(ls[9], 7, "-1")] + ls[10:], 10),
    "bad header": (lambda ls: ["t_s,rssi_x"] + ls[1:], 1),
}


@pytest.mark.parametrize("case", list(TICKS_CASES))
def test_bad_ticks_csv(good: Path, tmp_path: Path, case: str,
                       capsys: pytest.CaptureFixture[str]) -> None:
    d = _copy(good, tmp_path)
    edit, line = TICKS_CASES[case]
    (d / "ticks.csv").write_text("\n".join(edit(_ticks_lines(good))) + "\n")
    with pytest.raises(SessionError) as info:
        load_session(d)
    assert f"{d / 'ticks.csv'}:{line}: " in str(info.value)
    assert train_main(["--data", str(d), "--out",
                       str(tmp_path / "run")]) == 2
    _one_line(capsys, "host.train: error: ", f"ticks.csv:{line}:")


@pytest.mark.slow
def test_header_only_ticks_csv_is_a_clear_error_for_evaluate(good: Path, tmp_path: Path,
                                                              capsys) -> None:
    d = _copy(good, tmp_path)
    (d / "ticks.csv").write_text(_ticks_lines(good)[0] + "\n")
    rc = evaluate_main(["--data", str(d), "--protocols", "paper", "--models", "fcn",
                        "--baselines", "--iterations", "1", "--quiet"])
    assert rc == 2
    _one_line(capsys, "host.evaluate: error: ", "")


CAMERA_CASES = {
    "t_s NaN": ("nan,1.0,1.0,1.0", 3),
    "quality 5": ("0.2,1.0,1.0,5", 3),
    "x not a number": ("0.2,abc,1.0,1.0", 3),
    "time backwards": ("0.05,1.0,1.0,1.0", 3),
}


@pytest.mark.parametrize("case", list(CAMERA_CASES))
def test_bad_camera_csv(tmp_path: Path, case: str) -> None:
    row, line = CAMERA_CASES[case]
    path = tmp_path / "camera.csv"
    path.write_text(f"t_s,x_m,y_m,quality\n0.1,1.0,1.0,1.0\n{row}\n")
    with pytest.raises(SessionError, match=rf"camera.csv:{line}: "):
        read_camera(path)


HEADER = "t_s,x_m,y_m,quality,heading_deg,marker_id,heading_source"
HEADING_CASES = {
    "heading garbage": ("0.2,1,1,1,north,3,marker", "heading_deg 'north' is not a number"),
    "heading 360": ("0.2,1,1,1,360,3,marker", r"heading_deg 360 is not within \[0, 360\)"),
    "heading negative": ("0.2,1,1,1,-5,,motion", r"heading_deg -5 is not within"),
    "heading inf": ("0.2,1,1,1,inf,,motion", "heading_deg inf is not within"),
    "source unknown": ("0.2,1,1,1,10,,compass", "heading_source 'compass' is not one of"),
    "heading without source": ("0.2,1,1,1,10,,none", "heading_source none with heading_deg"),
    "source without heading": ("0.2,1,1,1,,,motion", "heading_source motion with heading_deg"),
    "marker without id": ("0.2,1,1,1,10,,marker", "heading_source marker without a marker_id"),
    "marker id garbage": ("0.2,1,1,1,10,-3,marker", "marker_id '-3' is not a non-negative"),
    "marker id unicode": ("0.2,1,1,1,10,\u00b2,marker", "marker_id '\u00b2' is not a non-neg"),
    "short row": ("0.2,1,1,1,10,3", "6 fields, expected 7"),
}


@pytest.mark.parametrize("case", list(HEADING_CASES))
def test_bad_heading_in_camera_csv(tmp_path: Path, case: str) -> None:
    row, message = HEADING_CASES[case]
    path = tmp_path / "camera.csv"
    path.write_text(f"{HEADER}\n0.1,1.0,1.0,1.0,45.00,3,marker\n{row}\n", encoding="utf-8")
    with pytest.raises(SessionError, match=rf"camera.csv:3: {message}"):
        read_camera(path)


REBUILD_CAMERA_CASES = {  # name: (camera.csv, where the one-line error points)
    "heading garbage": (f"{HEADER}\n0.1,1,1,1,45,3,marker\n"
                        f"{HEADING_CASES['heading garbage'][0]}\n", "camera.csv:3: heading_deg"),
    "heading 360": (f"{HEADER}\n0.1,1,1,1,45,3,marker\n{HEADING_CASES['heading 360'][0]}\n",
                    "camera.csv:3: heading_deg"),
    "quality not a number": ("t_s,x_m,y_m,quality\n0.1,1,1,1\n0.2,1,1,nope\n", "camera.csv:3:"),
}


@pytest.mark.parametrize("case", list(REBUILD_CAMERA_CASES))
def test_rebuild_with_a_bad_camera_row_names_file_and_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    camera, where = REBUILD_CAMERA_CASES[case]
    d = tmp_path / "rec"
    d.mkdir()
    (d / "session.json").write_text(json.dumps({
        "name": "s", "source": "collect", "tick_s": 0.05, "wap": {"x_m": 0, "y_m": 0},
        "nodes": [{"node_id": 0, "role": "target"}]}))
    with RawLogWriter(d / "raw.bin") as log:
        log.write_event(0.0, "recording_started")
    (d / "camera.csv").write_text(camera)
    assert collect_main(["rebuild", str(d)]) == 2
    _one_line(capsys, "host.collect: error: ", where)


AUTHORS_CASES = {
    "rssi not a number": (4, "abc", 3),
    "rssi 1e30": (5, "1e30", 3),
    "rssi zero (0 dBm)": (6, "0", 3),
    "distance NaN": (1, "nan", 3),
    "huge field": (7, "7" * 140_000, 3),
}


@pytest.mark.parametrize("case", list(AUTHORS_CASES))
def test_bad_authors_csv(tmp_path: Path, case: str) -> None:
    column, value, line = AUTHORS_CASES[case]
    good_row = ["0", "250.0", "0.12", "0.0", "60", "61", "62", "63", "64"]
    bad_row = list(good_row)
    bad_row[0], bad_row[3] = "1", "0.12"
    bad_row[column] = value
    path = tmp_path / "x_sorted.csv"
    path.write_text(",".join(EXPECTED_COLUMNS) + "\n" + ",".join(good_row) + "\n"
                    + ",".join(bad_row) + "\n" + ",".join(good_row) + "\n")
    with pytest.raises(SessionError, match=rf"x_sorted.csv:{line}: "):
        read_sankhe2019_csv(path)
