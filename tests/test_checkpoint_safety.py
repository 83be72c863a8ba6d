"""Checkpoints cannot run code: safetensors + JSON, a legacy checkpoint.pt only with
plain types, and a clear one-line error (exit 2) for anything else."""

from __future__ import annotations

import builtins
import json
import pickle
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.sessions import write_synthetic_session

import export.__main__ as export_cli
from host.learning.checkpoint import (
    CHECKPOINT_FILE,
    LEGACY_CHECKPOINT_FILE,
    WEIGHTS_FILE,
    CheckpointError,
    load_checkpoint,
    read_checkpoint,
)
from host.train.__main__ import main as train_main


class _Payload:
    """Unpickling this creates the file `marker` (an observable side effect)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):  # noqa: ANN204
        return builtins.open, (str(self.marker), "w")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("ckpt")
    data = write_synthetic_session(base / "day1", n_ticks=300)
    out = base / "run"
    assert train_main(["--data", str(data), "--model", "fcn", "--protocol", "paper",
                       "--iterations", "2", "--batch-size", "32", "--threads", "1",
                       "--no-plots", "--out", str(out)]) == 0
    return out


def _legacy_dir(tmp_path: Path, obj: object) -> Path:
    d = tmp_path / "legacy"
    d.mkdir()
    with open(d / LEGACY_CHECKPOINT_FILE, "wb") as f:
        pickle.dump(obj, f)
    return d


def test_a_malicious_pickle_is_refused_without_running(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    marker = tmp_path / "pwned"
    run = _legacy_dir(tmp_path, {"model_name": "lstm", "state_dict": _Payload(marker)})
    with pytest.raises(CheckpointError, match="refused"):
        load_checkpoint(run)
    assert not marker.exists()
    # and through the tool: one line, exit 2, still nothing executed
    rc = export_cli.main(["--run", str(run), "--out", str(tmp_path / "m.onnx")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert err.startswith("export: error: ") and LEGACY_CHECKPOINT_FILE in err
    assert not marker.exists()


def test_torch_save_of_an_object_is_refused_too(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    d = tmp_path / "legacy"
    d.mkdir()
    torch.save({"state_dict": {}, "x": _Payload(marker)}, d / LEGACY_CHECKPOINT_FILE)
    with pytest.raises(CheckpointError, match="refused"):
        read_checkpoint(d)
    assert not marker.exists()


def test_new_runs_write_safetensors_and_json_only(run_dir: Path) -> None:
    assert (run_dir / WEIGHTS_FILE).is_file() and (run_dir / CHECKPOINT_FILE).is_file()
    assert not (run_dir / LEGACY_CHECKPOINT_FILE).exists()
    meta = json.loads((run_dir / CHECKPOINT_FILE).read_text())
    assert meta["model_name"] == "fcn" and "state_dict" not in meta
    model, ckpt = load_checkpoint(run_dir)
    assert set(ckpt["state_dict"]) == set(model.state_dict())


def test_a_legacy_plain_checkpoint_still_loads(run_dir: Path, tmp_path: Path) -> None:
    _, ckpt = load_checkpoint(run_dir)
    d = tmp_path / "old"
    d.mkdir()
    torch.save(ckpt, d / LEGACY_CHECKPOINT_FILE)  # what earlier versions wrote
    model, again = load_checkpoint(d)
    for k, v in ckpt["state_dict"].items():
        assert torch.equal(v, again["state_dict"][k])


@pytest.mark.parametrize("case", ["empty-pt", "random-pt", "list-pt", "junk-pt", "empty-json",
                                  "json-list", "bad-json", "non-utf8", "no-weights",
                                  "junk-weights", "wrong-type", "unknown-kwarg",
                                  "wrong-shape", "nan-norm"])
def test_bad_checkpoints_are_one_line_errors(run_dir: Path, tmp_path: Path, case: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / case
    d.mkdir()
    meta = json.loads((run_dir / CHECKPOINT_FILE).read_text())
    weights = (run_dir / WEIGHTS_FILE).read_bytes()
    if case.endswith("-pt"):
        body = {"empty-pt": b"", "random-pt": bytes(range(256)) * 4, "junk-pt": b"junk",
                "list-pt": pickle.dumps([1, 2, 3])}[case]
        (d / LEGACY_CHECKPOINT_FILE).write_bytes(body)
    else:
        text = json.dumps(meta)
        if case == "empty-json":
            text = ""
        elif case == "json-list":
            text = "[1, 2]"
        elif case == "bad-json":
            text = "{\n\"model_name\": \n"
        elif case == "wrong-type":
            text = json.dumps({**meta, "node_ids": 5})
        elif case == "unknown-kwarg":
            text = json.dumps({**meta, "model_kwargs": {**meta["model_kwargs"], "foo": 1}})
        elif case == "wrong-shape":
            text = json.dumps({**meta, "model_kwargs": {**meta["model_kwargs"],
                                                        "n_bins": 7}})
        elif case == "nan-norm":
            text = json.dumps({**meta, "norm_std": [float("nan")] * 5})
        raw = b"\xff\xfe{" if case == "non-utf8" else text.encode()
        (d / CHECKPOINT_FILE).write_bytes(raw)
        if case != "no-weights":
            (d / WEIGHTS_FILE).write_bytes(b"\x00" * 40 if case == "junk-weights" else weights)
    with pytest.raises(CheckpointError):
        load_checkpoint(d)
    rc = export_cli.main(["--run", str(d), "--out", str(tmp_path / "m.onnx")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and str(d) in err, err


_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**4, 10**4) | st.floats() | st.text(max_size=6),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner,
                                                                max_size=3),
    max_leaves=8)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(["model_name", "model_kwargs", "norm_mean", "norm_std",
                            "bin_edges", "window", "node_ids", "node_roles", "tick_s",
                            "format"]), value=_values)
def test_any_field_of_checkpoint_json_is_read_or_refused_in_one_line(run_dir: Path,
                                                                      tmp_path: Path,
                                                                      key: str,
                                                                      value: object) -> None:
    d = tmp_path / "fuzz"
    d.mkdir(exist_ok=True)
    meta = json.loads((run_dir / CHECKPOINT_FILE).read_text())
    meta[key] = value
    (d / CHECKPOINT_FILE).write_text(json.dumps(meta))
    (d / WEIGHTS_FILE).write_bytes((run_dir / WEIGHTS_FILE).read_bytes())
    try:
        load_checkpoint(d)
    except CheckpointError as exc:
        assert "\n" not in str(exc) and str(d) in str(exc)
