"""The session format: round trips, and clear errors on malformed directories."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from host.core.camera_file import CameraSample, read_camera, write_camera
from host.core.csv_rows import csv_rows, parse_row, plain_numbers
from host.core.session import (
    NodeInfo,
    Point,
    SessionError,
    SessionMeta,
    TickTable,
    find_sessions,
    load_session,
    read_meta,
    read_ticks,
    write_meta,
    write_ticks,
)


def _meta() -> SessionMeta:
    return SessionMeta(
        name="s1", source="test", tick_s=0.05, wap=Point(0.0, 1.376),
        nodes=[NodeInfo(0, "target"), NodeInfo(1, "reference", 2.28, -1.476)],
        firmware={"protocol_version": 1}, extra={"seed": 3},
    )


def _table(n: int = 5) -> TickTable:
    rssi = np.array([[-50.0, -60.0]] * n, dtype=np.float32)
    rssi[0, 1] = np.nan
    age = np.zeros((n, 2), dtype=np.float32)
    age[0, 1] = np.nan
    distance = np.linspace(1.0, 2.0, n)
    distance[2] = np.nan
    return TickTable(t_s=np.arange(n) * 0.05, node_ids=(0, 1), rssi_dbm=rssi, age_s=age,
                     distance_m=distance, x_m=np.full(n, np.nan), y_m=np.zeros(n))


def test_meta_round_trip(tmp_path):
    write_meta(tmp_path, _meta())
    back = read_meta(tmp_path)
    assert back == _meta()
    assert back.target_ids == (0,) and back.reference_ids == (1,)


def test_ticks_round_trip_keeps_gaps(tmp_path):
    table = _table()
    write_ticks(tmp_path / "ticks.csv", table)
    back = read_ticks(tmp_path / "ticks.csv")
    assert back.node_ids == (0, 1)
    np.testing.assert_allclose(back.t_s, table.t_s)
    np.testing.assert_array_equal(np.isnan(back.rssi_dbm), np.isnan(table.rssi_dbm))
    assert math.isnan(back.distance_m[2]) and back.distance_m[4] == pytest.approx(2.0)
    assert back.column(1) == 1


def test_ticks_output_is_byte_stable(tmp_path):
    write_ticks(tmp_path / "a.csv", _table())
    write_ticks(tmp_path / "b.csv", _table())
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def _row_by_row(path):
    header, rows = csv_rows(path)
    return header, np.array([parse_row(path, line, row, len(header)) for line, row in rows],
                            dtype=np.float64)


def test_plain_numbers_reads_the_same_floats_as_the_row_reader(tmp_path):
    path = tmp_path / "ticks.csv"
    table = _table(40)
    table.rssi_dbm[5:9, 0] = np.nan  # runs of empty fields, first column too
    table.t_s[3] = 0.1234567  # written as 0.1235: the decimal text is what is compared
    write_ticks(path, table)
    header, data, lines = plain_numbers(path)
    want_header, want = _row_by_row(path)
    assert header == want_header and lines == list(range(2, 42))
    assert data.tobytes() == want.tobytes()  # bit for bit, NaNs included


@pytest.mark.parametrize("edit", [
    lambda t: t.replace("-50.0000", '"-50.0000"', 1),  # quoted
    lambda t: t.replace("-50.0000", "inf", 1),  # letters
    lambda t: t.replace("-50.0000", "1e999", 1),  # infinite
    lambda t: t.replace("\n", "\n\n", 2),  # a blank line: line numbers would shift
    lambda t: t.replace("-50.0000,", "-50.0000,1,", 1),  # a row too wide
    lambda t: t[:-1],  # torn last line
])
def test_plain_numbers_leaves_anything_else_to_the_row_reader(tmp_path, edit):
    path = tmp_path / "ticks.csv"
    write_ticks(path, _table())
    path.write_text(edit(path.read_text()))
    assert plain_numbers(path) is None


def test_a_bad_tick_row_is_named_by_its_line_on_either_reader(tmp_path):
    path = tmp_path / "ticks.csv"
    table = _table(6)
    table.age_s[3, 0] = -1.0  # plain numbers: the fast reader reads it, the check names it
    write_ticks(path, table)
    assert plain_numbers(path) is not None
    with pytest.raises(SessionError, match=r"ticks.csv:5: age_0 is negative"):
        read_ticks(path)


def test_camera_round_trip(tmp_path):
    samples = [CameraSample(0.0, 1.0, 2.0, 1.0), CameraSample(0.05, math.nan, math.nan, 0.0)]
    write_camera(tmp_path / "camera.csv", samples)
    back = read_camera(tmp_path / "camera.csv")
    assert back[0] == samples[0] and back[1].quality == 0.0 and math.isnan(back[1].x_m)


def test_camera_heading_round_trip_and_wrapping(tmp_path):
    samples = [CameraSample(0.0, 1.0, 2.0, 1.0, 359.996, 7, "marker"),  # rounds to 0.00
               CameraSample(0.05, 1.01, 2.0, 0.9, -90.0, None, "motion"),
               CameraSample(0.1, math.nan, math.nan, 0.0)]
    write_camera(tmp_path / "camera.csv", samples)
    lines = (tmp_path / "camera.csv").read_text().splitlines()
    assert lines[0] == "t_s,x_m,y_m,quality,heading_deg,marker_id,heading_source"
    assert lines[1].endswith(",0.00,7,marker") and lines[2].endswith(",270.00,,motion")
    assert lines[3] == "0.1000,,,0.0000,,,none"
    back = read_camera(tmp_path / "camera.csv")
    assert (back[0].heading_deg, back[0].marker_id, back[0].heading_source) == (0.0, 7, "marker")
    assert (back[1].heading_deg, back[1].marker_id, back[1].heading_source) == (
        270.0, None, "motion")
    assert math.isnan(back[2].heading_deg) and back[2].heading_source == "none"


def test_camera_csv_from_before_the_heading_still_loads(tmp_path):
    path = tmp_path / "camera.csv"
    path.write_text("t_s,x_m,y_m,quality\n0.0,1.0,2.0,1.0\n0.05,,,0\n")
    back = read_camera(path)
    assert [(s.t_s, s.x_m, s.quality) for s in back[:1]] == [(0.0, 1.0, 1.0)]
    assert all(math.isnan(s.heading_deg) and s.marker_id is None
               and s.heading_source == "none" for s in back)


def test_table_shape_mismatch_is_refused():
    with pytest.raises(SessionError, match="rssi_dbm has shape"):
        TickTable(t_s=np.zeros(3), node_ids=(0,), rssi_dbm=np.zeros((2, 1)),
                  age_s=np.zeros((3, 1)), distance_m=np.zeros(3), x_m=np.zeros(3),
                  y_m=np.zeros(3))


def test_load_session_errors_name_the_problem(tmp_path):
    with pytest.raises(SessionError, match="not a session"):
        load_session(tmp_path)
    (tmp_path / "session.json").write_text("{not json")
    with pytest.raises(SessionError, match="not valid JSON"):
        load_session(tmp_path)
    (tmp_path / "session.json").write_text(json.dumps({"name": "x"}))
    with pytest.raises(SessionError, match="missing field"):
        load_session(tmp_path)
    write_meta(tmp_path, _meta())
    with pytest.raises(SessionError, match="rebuild"):
        load_session(tmp_path)
    write_ticks(tmp_path / "ticks.csv", _table())
    assert len(load_session(tmp_path).ticks) == 5


def test_newer_schema_is_refused(tmp_path):
    raw = json.loads(_meta().to_json())
    raw["schema_version"] = 99
    (tmp_path / "session.json").write_text(json.dumps(raw))
    with pytest.raises(SessionError, match="newer"):
        read_meta(tmp_path)


def test_find_sessions(tmp_path):
    for name in ("b", "a"):
        write_meta(tmp_path / name, _meta())
    assert [p.name for p in find_sessions(tmp_path)] == ["a", "b"]
    assert find_sessions(tmp_path / "a") == [tmp_path / "a"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(SessionError, match="no session directories"):
        find_sessions(tmp_path / "empty")
