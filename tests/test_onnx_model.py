"""A wrong model file is refused with one line, exit 2, before any data is read."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from host.estimation.model_input import ModelInput
from host.runtime.onnx_model import ModelError, load_model


def _edited(model_path: Path, out: Path, edit) -> Path:  # noqa: ANN001
    model = onnx.load(str(model_path))
    edit(model)
    onnx.save(model, str(out))
    return out


def _set_prop(model: onnx.ModelProto, key: str, value: str) -> None:
    """The metadata value under `key` replaced, or added where the file has none."""
    for p in model.metadata_props:
        if p.key == key:
            p.value = value
            return
    model.metadata_props.add(key=key, value=value)


def _drop_props(model: onnx.ModelProto, *keys: str) -> None:
    kept = [(p.key, p.value) for p in model.metadata_props if p.key not in keys]
    del model.metadata_props[:]
    for k, v in kept:
        model.metadata_props.add(key=k, value=v)


def _identity_graph(model_path: Path, out: Path) -> Path:
    """A valid ONNX file with our metadata but a foreign signature."""
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, ["batch", 20, 5])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, ["batch", 20, 5])
    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "g", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    for p in onnx.load(str(model_path)).metadata_props:
        model.metadata_props.add(key=p.key, value=p.value)
    onnx.save(model, str(out))
    return out


def _scale_edges(model: onnx.ModelProto, factor: float, shift: float) -> None:
    edges = next(json.loads(p.value) for p in model.metadata_props if p.key == "bin_edges_m")
    _set_prop(model, "bin_edges_m", json.dumps([e * factor + shift for e in edges]))


def _fill(model: onnx.ModelProto, name: str, value: float) -> None:
    """Every value of the graph's initializer `name` (the baked-in std, bin centres)."""
    init = next(i for i in model.graph.initializer if i.name == name)
    array = numpy_helper.to_array(init)
    init.CopyFrom(numpy_helper.from_array(np.full_like(array, value), name))


def _with_prop(key: str, value: str):  # noqa: ANN202
    """A case's maker: the good model with one metadata value replaced."""
    return lambda m, d: _edited(m, d / f"{key}.onnx", lambda x: _set_prop(x, key, value))


def _written(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


BAD_MODELS = {
    "garbage": (lambda m, d: _written(d / "g.onnx", b"\x00not a model" * 50),
                "not an ONNX model"),
    "truncated": (lambda m, d: _written(d / "t.onnx", m.read_bytes()[:3000]),
                  "not an ONNX model"),
    "missing": (lambda m, d: d / "nothing.onnx", "no such model file"),
    "no metadata": (lambda m, d: _edited(m, d / "n.onnx", lambda x: _drop_props(
        x, "window", "bin_edges_m")), "metadata is missing window, bin_edges_m"),
    "window mismatch": (_with_prop("window", "32"), "does not match the metadata"),
    "node mismatch": (lambda m, d: _edited(m, d / "k.onnx", lambda x: (
        _set_prop(x, "node_ids", "[0, 1, 2, 3]"),
        _set_prop(x, "node_roles", '["target", "reference", "reference", "reference"]'),
        _set_prop(x, "norm_mean", "[0, 0, 0, 0]"), _set_prop(x, "norm_std", "[1, 1, 1, 1]"))),
        "does not match the metadata"),
    "foreign signature": (lambda m, d: _identity_graph(m, d / "i.onnx"),
                          "expected only 'rssi_dbm'"),
    "bad json": (_with_prop("bin_edges_m", "[1, 2"), "not valid JSON"),
    "node_ids an int": (_with_prop("node_ids", "5"), "node_ids 5 is not a list"),
    "node_ids strings": (_with_prop("node_ids", '["a", "b", "c", "d", "e"]'),
                         "is not a list of node ids"),
    "metrics a list": (_with_prop("metrics", "[1, 2]"),
                       "metrics is a list, expected an object"),
    "roles an int": (_with_prop("node_roles", "3"), "node_roles is not a list"),
    "norm_std zero": (_with_prop("norm_std", "[0, 1, 1, 1, 1]"), "norm_std holds a value <= 0"),
    "edges strings": (_with_prop("bin_edges_m", '["a", "b"]'),
                      "bin_edges_m is not a list of finite numbers"),
    "tick_s a string": (_with_prop("tick_s", '"fast"'),
                        "tick_s='fast' is not a tick of 0.001-10 s"),
    "window a float": (_with_prop("window", "20.5"), "window=20.5 is not a positive integer"),
    "negative diffusion": (_with_prop("tracking",
                                      '{"diffusion_m2ps": -0.01, "temperature": 100}'),
                           "tracking.diffusion_m2ps=-0.01 is outside (0, 100]"),
    "walk a string": (_with_prop("tracking", '{"walk_m2ps": "fast", "temperature": 100}'),
                      "tracking.walk_m2ps='fast' is outside (0, 100]"),
    "negative jump rate": (_with_prop("tracking", '{"walk_m2ps": 0.01, '
                                      '"walk_jump_rate_ps": -1, "temperature": 100}'),
                           "tracking.walk_jump_rate_ps=-1 is outside [0, 100]"),
    # issue 25: metadata that sizes work, or that the graph does not bear out
    "window 1e9": (_with_prop("window", "1000000000"),
                   "window=1000000000 x 5 nodes is more than 4096"),
    "tick 1e-9": (_with_prop("tick_s", "1e-9"), "tick_s=1e-09 is not a tick of 0.001-10 s"),
    "bins x10": (lambda m, d: _edited(m, d / "bx.onnx", lambda x: _scale_edges(x, 10, 0)),
                 "bin_edges_m does not match the graph"),
    "bins shifted": (lambda m, d: _edited(m, d / "bs.onnx", lambda x: _scale_edges(x, 1, 1)),
                     "bin_edges_m does not match the graph"),
    "bins past 1 km": (lambda m, d: _edited(m, d / "bk.onnx", lambda x: _scale_edges(
        x, 1e4, 0)), "expected at most 1024 within 0-1000 m"),
    "bins decreasing": (lambda m, d: _edited(m, d / "bd.onnx", lambda x: _scale_edges(
        x, -1, 100)), "bin_edges_m must be strictly increasing"),
    "interval 7": (_with_prop("tracking", '{"interval": 7, "temperature": 1}'),
                   "tracking.interval=7 is outside"),
    "negative spread": (_with_prop("tracking", '{"output_spread_m": -0.2}'),
                        "tracking.output_spread_m=-0.2 is outside"),
    "settle 1e9 s": (_with_prop("model_input", '{"reference_settle_s": 1e9}'),
                     "model_input.reference_settle_s=1000000000.0 is not a number"),
    "input record and flat fields": (_with_prop("running_centre", "true"),
                                     "has both model_input and the flat running_centre"),
    "input record unknown field": (_with_prop("model_input", '{"centre": true}'),
                                   "model_input {'centre': True} is not an object of"),
    "input record a list": (_with_prop("model_input", "[true]"), "is not an object of"),
    "input flag a number": (_with_prop("model_input", '{"zero_references": 1}'),
                            "model_input.zero_references=1 is not true or false"),
    "input centred and levelled": (
        _with_prop("model_input", '{"running_centre": true, "reference_settle_s": 60}'),
        "running_centre and reference_settle_s > 0 cannot be combined"),
    "NaN normalisation in the graph": (lambda m, d: _edited(m, d / "nn.onnx", lambda x: _fill(
        x, "std", np.nan)), "its output does not depend on its input"),
    "a graph answering 0 m": (lambda m, d: _edited(m, d / "z.onnx", lambda x: _fill(
        x, "centres", 0.0)), "does not match the graph: it answers 0 m for bin"),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(BAD_MODELS))
def test_bad_model_is_refused_in_one_line(case: str, model_path: Path, tmp_path: Path) -> None:
    make, reason = BAD_MODELS[case]
    bad = make(model_path, tmp_path)
    with pytest.raises(ModelError, match=re.escape(reason)) as info:
        load_model(bad, threads=1)
    assert "\n" not in str(info.value) and str(bad) in str(info.value)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["truncated", "window mismatch", "no metadata"])
def test_infer_refuses_bad_model_before_reading_data(case: str, model_path: Path,
                                                     tmp_path: Path) -> None:
    bad = BAD_MODELS[case][0](model_path, tmp_path)
    # The port does not exist: had infer touched the source first, it would say so instead.
    proc = subprocess.run([sys.executable, "-m", "host.infer", "--onnx", str(bad), "--port",
                           str(tmp_path / "no-such-port")], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("host.infer: error: refused model:"), proc.stderr
    assert "no-such-port" not in proc.stderr and proc.stdout == ""


def test_a_file_with_the_input_fields_flat_still_loads(model_path: Path,
                                                       tmp_path: Path) -> None:
    """Files exported before the input was one record carry its three fields flat."""
    def flatten(m: onnx.ModelProto) -> None:
        _drop_props(m, "model_input")
        for key, value in (("reference_settle_s", "0.0"), ("running_centre", "true"),
                           ("zero_references", "true")):
            _set_prop(m, key, value)
    old = _edited(model_path, tmp_path / "flat.onnx", flatten)
    spec = load_model(old, threads=1).meta.model_input
    assert spec == ModelInput(0.0, running_centre=True, zero_references=True)
    # and a new file carries the one record, nothing flat
    props = {p.key for p in onnx.load(str(model_path)).metadata_props}
    assert "model_input" in props and not props & {"running_centre", "zero_references",
                                                   "reference_settle_s"}
