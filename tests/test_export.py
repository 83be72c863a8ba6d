"""Export: a tiny trained LSTM to ONNX, verified against PyTorch; and the shared fixtures
(a synthetic session, its raw.bin stream, a tiny exported model) the infer and
model-loading tests build on."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from support.export_model import TICK_S, write_synthetic_session

from export.__main__ import export, main
from export.checkpoint import ExportError
from host.runtime.onnx_model import ModelMetadata, load_model

pytestmark = pytest.mark.slow  # trains and exports a model


def test_export_writes_verified_model_with_metadata(model_path: Path) -> None:
    model = onnx.load(str(model_path))
    assert model.opset_import[0].version >= 17
    meta = ModelMetadata.from_props({p.key: p.value for p in model.metadata_props})
    assert meta.window == 20 and meta.node_ids == [0, 1, 2, 3, 4]
    assert meta.node_roles == ["target"] + ["reference"] * 4
    assert len(meta.bin_edges_m) == 31 and meta.tick_s == pytest.approx(TICK_S)
    assert meta.protocol == "paper" and "mae_cm" in meta.metrics
    assert len(meta.data_fingerprint) == 64
    assert {"torch", "onnx", "onnxruntime", "package", "wire_protocol"} <= set(meta.versions)
    assert meta.parity["windows"] >= 1000
    assert meta.parity["max_abs_logit_diff"] <= 1e-4 and meta.parity["argmax_mismatches"] == 0
    assert "constant_baseline" in meta.metrics


def test_export_stores_the_constant_prediction_of_the_last_fold(model_path: Path) -> None:
    """The value host.infer scores live: the training mean of the checkpoint's own fold."""
    from export.parity import load_series
    from host.learning.dataset import make_windows
    from host.learning.splits import make_splits

    meta = load_model(model_path).meta
    base = model_path.parent
    config = json.loads((base / "run" / "config.json").read_text())
    windows = make_windows(load_series(base / "data", meta), meta.window)
    last = make_splits(windows, config["protocol"], int(config.get("seed", 0)),
                       n_folds=int(config.get("n_folds", 5)))[-1]
    assert meta.constant_prediction_m == pytest.approx(float(np.mean(windows.y_m[last.train])))


def test_export_copies_the_runs_constant_which_the_one_scoring_function_reproduces(
        model_path: Path) -> None:
    """The constant in the model is the run's own (metrics.json "constant"); recomputing it
    from config.json (what export does for a run without one) gives the same numbers."""
    from export.baseline import constant_baseline, stored_constant
    from export.parity import load_series

    meta = load_model(model_path).meta
    run = model_path.parent / "run"
    stored = stored_constant(run)
    assert stored is not None and meta.metrics["constant_baseline"] == stored
    config = json.loads((run / "config.json").read_text())
    recomputed = constant_baseline(load_series(model_path.parent / "data", meta), config)
    assert not recomputed.stored and recomputed.metrics == stored
    assert recomputed.prediction_m == meta.constant_prediction_m


def test_a_config_with_an_unknown_setting_is_an_error_naming_the_file(
        model_path: Path, tmp_path: Path) -> None:
    from export.baseline import constant_baseline
    from host.core.errors import InputError

    with pytest.raises(InputError, match=r"config\.json: unknown training setting\(s\) lrr"):
        constant_baseline([], {"protocol": "paper", "lrr": 1.0}, None, tmp_path / "config.json")


def test_graph_takes_raw_dbm_with_dynamic_batch_and_matches_pytorch(model_path: Path,
                                                                    tmp_path: Path) -> None:
    from host.learning.checkpoint import load_checkpoint

    run = model_path.parent / "run"
    network, ckpt = load_checkpoint(run)
    session = ort.InferenceSession(str(model_path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(5)
    for batch in (1, 7, 300):
        raw = rng.uniform(-80, -40, (batch, 20, 5)).astype(np.float32)
        logits, probs, distance, chosen = session.run(None, {"rssi_dbm": raw})
        norm = (raw - np.array(ckpt["norm_mean"])) / np.array(ckpt["norm_std"])
        with torch.no_grad():
            expected = network(torch.from_numpy(norm.astype(np.float32))).numpy()
        assert logits.shape == (batch, 30) and distance.shape == (batch,)
        assert np.max(np.abs(logits - expected)) <= 1e-4
        np.testing.assert_array_equal(chosen, expected.argmax(axis=1))
        np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-5)
        edges = np.array(ckpt["bin_edges"])
        np.testing.assert_allclose(distance, ((edges[:-1] + edges[1:]) / 2)[chosen], atol=1e-6)


def test_parity_failure_is_reported_with_its_size(model_path: Path, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    import export.__main__ as cli
    from export.parity import check_parity

    def skewed(onnx_bytes, wrapped, windows, label):  # noqa: ANN001
        # PyTorch's side sees shifted input: exactly the mismatch the check exists to catch.
        wrapped.mean.add_(5.0)
        return check_parity(onnx_bytes, wrapped, windows, label)

    monkeypatch.setattr(cli, "check_parity", skewed)
    out = tmp_path / "m.onnx"
    with pytest.raises(ExportError, match=r"parity check failed: .*max \|Δlogit\| = "):
        export(model_path.parent / "run", out, model_path.parent / "data")
    assert not out.exists()


def test_export_needs_enough_real_windows(model_path: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    short = write_synthetic_session(tmp_path / "short", seconds=10.0)
    rc = main(["--run", str(model_path.parent / "run"), "--out", str(tmp_path / "x.onnx"),
               "--data", str(short)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "at least 1000" in err and len(err.splitlines()) == 1


def test_export_refuses_a_directory_without_checkpoint(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["--run", str(tmp_path), "--out", str(tmp_path / "x.onnx")])
    assert rc == 2 and "no checkpoint.json" in capsys.readouterr().err


def test_loaded_model_reports_its_metadata(model_path: Path) -> None:
    model = load_model(model_path, threads=1)
    pred = model.predict(np.full((3, 20, 5), -60.0, np.float32))
    assert pred.distance_m.shape == (3,) and np.all(pred.confidence > 0)
    assert model.calls == 1
    assert json.loads(json.dumps(model.meta.metrics))  # plain JSON all the way down


def test_the_parity_data_is_named_relative_to_the_working_directory(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The model file must not carry the machine's own paths: `make model` in any clone
    writes build/model/data, and so the same bytes."""
    from export.__main__ import _data_label
    monkeypatch.chdir(tmp_path)
    (tmp_path / "build" / "model" / "data").mkdir(parents=True)
    assert _data_label(Path("build/model/data")) == "build/model/data"
    assert _data_label(tmp_path / "build" / "model" / "data") == "build/model/data"
    elsewhere = tmp_path.parent / "elsewhere"
    assert _data_label(elsewhere) == str(elsewhere)


def test_the_logit_limit_scales_with_the_logit() -> None:
    """float32 keeps about seven digits: a log-probability near a closed-form model's
    floor (-69) may differ by more than 1e-4 and still agree to 3e-5 of itself; a logit
    near 0 may not."""
    from export.parity import MAX_LOGIT_DIFF, ParityReport

    def report(diff: float, logit: float) -> ParityReport:
        return ParityReport(8192, diff, 0, 0.0, "d",
                            max_scaled_logit_diff=diff / max(1.0, abs(logit)))

    assert report(2.75e-4, -55.2).passed
    assert not report(2.75e-4, -0.5).passed and not report(1e-2, -55.2).passed
    assert report(MAX_LOGIT_DIFF, 0.1).passed
    assert "max_scaled_logit_diff" not in report(1e-6, 1.0).as_dict()  # metadata unchanged
