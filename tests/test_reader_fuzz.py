"""Generated bad input for every reader: each either reads the file or raises the
package's one-line InputError naming the file; nothing else escapes."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.sessions import write_synthetic_session

from host.core.camera_file import read_camera
from host.core.errors import InputError
from host.core.sankhe2019 import EXPECTED_COLUMNS, read_sankhe2019_csv
from host.core.session import read_meta, read_ticks
from host.runtime.onnx_model import ModelError, ModelMetadata

FUZZ = settings(max_examples=120, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=4),
    max_leaves=12)


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_session(tmp_path_factory.mktemp("good") / "day", n_ticks=60)


def _only_input_errors(fn, path: Path) -> None:  # noqa: ANN001
    try:
        fn()
    except InputError as exc:
        text = str(exc)
        assert "\n" not in text and str(path) in text, text


@FUZZ
@given(field=st.sampled_from(["name", "source", "tick_s", "wap", "nodes", "schema_version",
                              "camera", "extra", "started_utc"]), value=json_values)
@pytest.mark.slow
def test_session_json_fields(good: Path, field: str, value: object) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "s"
        shutil.copytree(good, d)
        meta = json.loads((d / "session.json").read_text())
        meta[field] = value
        (d / "session.json").write_text(json.dumps(meta))
        _only_input_errors(lambda: read_meta(d), d / "session.json")


@FUZZ
@given(node=st.dictionaries(st.sampled_from(["node_id", "role", "x_m", "y_m", "mac",
                                             "other"]), json_values, max_size=5))
@pytest.mark.slow
def test_session_json_nodes(good: Path, node: dict) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "s"
        shutil.copytree(good, d)
        meta = json.loads((d / "session.json").read_text())
        meta["nodes"][2] = node
        (d / "session.json").write_text(json.dumps(meta))
        _only_input_errors(lambda: read_meta(d), d / "session.json")


cells = st.text(alphabet="0123456789.-+eE naif,\"\n\r\x00\xff", max_size=12)


@pytest.mark.slow
@FUZZ
@given(row=st.integers(1, 40), text=cells)
def test_ticks_csv_rows(good: Path, row: int, text: str) -> None:
    lines = (good / "ticks.csv").read_text().splitlines()
    lines[row] = text
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ticks.csv"
        path.write_text("\n".join(lines) + "\n", encoding="utf-8", errors="surrogateescape")
        _only_input_errors(lambda: read_ticks(path), path)


@FUZZ
@given(data=st.binary(max_size=300))
def test_camera_csv_bytes(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "camera.csv"
        path.write_bytes(b"t_s,x_m,y_m,quality\n0.1,1,1,1\n" + data)
        _only_input_errors(lambda: read_camera(path), path)


@FUZZ
@given(cell=st.integers(1, 8), text=cells)
def test_authors_csv_cells(cell: int, text: str) -> None:
    rows = [[str(k), "250", "0.12", f"{0.12 * k:.2f}", "60", "61", "62", "63", "64"]
            for k in range(4)]
    rows[2][cell] = text
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "x.csv"
        body = ",".join(EXPECTED_COLUMNS) + "\n" + "\n".join(",".join(r) for r in rows)
        path.write_text(body + "\n")
        _only_input_errors(lambda: read_sankhe2019_csv(path), path)


GOOD_PROPS = ModelMetadata(
    window=20, node_ids=[0, 1, 2, 3, 4], node_roles=["target"] + ["reference"] * 4,
    tick_s=0.05, bin_edges_m=[0.5, 1.0, 1.5], model_name="lstm", data_fingerprint="x",
    protocol="loso", metrics={}, norm_mean=[-60.0] * 5, norm_std=[3.0] * 5).to_props()


@pytest.mark.slow
@FUZZ
@given(key=st.sampled_from(sorted(GOOD_PROPS)), value=json_values)
def test_onnx_metadata_props(key: str, value: object) -> None:
    props = dict(GOOD_PROPS)
    props[key] = value if isinstance(value, str) else json.dumps(value)
    try:
        ModelMetadata.from_props(props)
    except ModelError as exc:
        assert "\n" not in str(exc)
