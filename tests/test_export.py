"""Export: a tiny trained LSTM to ONNX, verified against PyTorch; and the shared fixtures
(a synthetic session, its raw.bin stream, a tiny exported model) the infer and
model-loading tests build on."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from export.__main__ import export, main
from export.checkpoint import ExportError
from host.core.session import (
    CameraSample,
    NodeInfo,
    Point,
    SessionMeta,
    TickTable,
    write_camera,
    write_meta,
    write_ticks,
)
from host.link.protocol import FLAG_ASSOCIATED, Reading, encode_frame
from host.link.rawlog import RawLogWriter
from host.runtime.onnx_model import ModelMetadata, load_model

TICK_S = 0.05
WAP = Point(0.0, 1.376)
REFS = {1: (2.28, -1.476), 2: (2.28, 1.376), 3: (-1.868, -1.476), 4: (-1.868, 1.376)}
TINY_MODEL = ["--set", "cells=[8,8]", "--set", "hidden=[8]"]


def robot_path(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A slow figure that sweeps distances of about 0.5 to 3 m from the WAP."""
    return 1.6 * np.sin(2 * math.pi * t / 40.0), 0.2 + 1.2 * np.cos(2 * math.pi * t / 29.0)


def path_loss_dbm(x: np.ndarray, y: np.ndarray, at: tuple[float, float]) -> np.ndarray:
    d = np.hypot(x - at[0], y - at[1]) + 0.3
    return -38.0 - 22.0 * np.log10(d)


def node_rssi(t: np.ndarray, rng: np.random.Generator) -> dict[int, np.ndarray]:
    """Integer dBm per node: the target sees the WAP, each reference the robot's shadow."""
    x, y = robot_path(t)
    out = {0: path_loss_dbm(x, y, (WAP.x_m, WAP.y_m))}
    for node, pos in REFS.items():
        out[node] = -55.0 + 0.3 * path_loss_dbm(x, y, pos)
    return {k: np.round(v + rng.normal(0, 1.0, len(t))) for k, v in out.items()}


def write_synthetic_session(directory: Path, seconds: float = 90.0, seed: int = 0,
                            extra_targets: tuple[int, ...] = ()) -> Path:
    """session.json, ticks.csv and camera.csv of a robot on `robot_path`."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds / TICK_S)) * TICK_S
    x, y = robot_path(t)
    rssi = node_rssi(t, rng)
    ids = (0, 1, 2, 3, 4)
    nodes = [NodeInfo(0, "target")] + [NodeInfo(i, "reference", *REFS[i]) for i in REFS]
    nodes += [NodeInfo(i, "target") for i in extra_targets]
    meta = SessionMeta(name=directory.name, source="sim", tick_s=TICK_S, wap=WAP, nodes=nodes,
                       extra={"truth_target": 0})
    write_meta(directory, meta)
    table = TickTable(t_s=t, node_ids=ids,
                      rssi_dbm=np.stack([rssi[i] for i in ids], axis=1).astype(np.float32),
                      age_s=np.zeros((len(t), 5), np.float32),
                      distance_m=np.hypot(x - WAP.x_m, y - WAP.y_m), x_m=x, y_m=y)
    write_ticks(directory / "ticks.csv", table)
    write_camera(directory / "camera.csv",
                 [CameraSample(float(a), float(b), float(c), 1.0) for a, b, c in zip(t, x, y,
                                                                                    strict=True)])
    return directory


def reading_frames(t_s: float, rssi: dict[int, float], seq: int) -> bytes:
    return b"".join(
        encode_frame(Reading(node_id=n, role="target" if n == 0 or n >= 5 else "reference",
                             seq=seq & 0xFFFF, node_ms=int(t_s * 1000), rssi_dbm=int(v),
                             flags=FLAG_ASSOCIATED, coord_ms=int(t_s * 1000)))
        for n, v in rssi.items())


def stream_chunks(seconds: float, seed: int = 1, silent: dict[int, float] | None = None,
                  extra_targets: tuple[int, ...] = ()) -> list[tuple[float, bytes]]:
    """(host time, bytes) per tick: every node's READING, 3 ms after the tick.

    `silent` maps a node to the time from which it says nothing more."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds / TICK_S)) * TICK_S
    rssi = node_rssi(t, rng)
    for k, extra in enumerate(extra_targets):
        rssi[extra] = np.roll(rssi[0], 37 * (k + 1))
    silent = silent or {}
    chunks = []
    for k, tk in enumerate(t):
        values = {n: float(v[k]) for n, v in rssi.items() if tk < silent.get(n, math.inf)}
        chunks.append((float(tk) + 0.003, reading_frames(float(tk), values, k)))
    return chunks


def write_recording(directory: Path, seconds: float = 20.0, **kwargs: object) -> Path:
    """A session directory with raw.bin (the stream above) and the camera's truth."""
    extra = tuple(kwargs.get("extra_targets", ()))  # type: ignore[arg-type]
    write_synthetic_session(directory, seconds, seed=3, extra_targets=extra)
    with RawLogWriter(directory / "raw.bin") as log:
        for t_s, data in stream_chunks(seconds, **kwargs):  # type: ignore[arg-type]
            log.write_serial(t_s, data)
    return directory


def train_tiny_run(base: Path) -> tuple[Path, Path]:
    """(run directory, data directory) of an LSTM trained for a few iterations."""
    from host.train.__main__ import main as train_main

    data = write_synthetic_session(base / "data" / "synthetic")
    run = base / "run"
    rc = train_main(["--data", str(data), "--model", "lstm", "--protocol", "paper",
                     "--iterations", "30", "--batch-size", "64", "--eval-every", "30",
                     "--threads", "1", "--no-plots", "--out", str(run), *TINY_MODEL])
    assert rc == 0
    return run, data


def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny exported model, built once per test session and shared by the test modules."""
    base = tmp_path_factory.getbasetemp() / "tiny-model"
    onnx_path = base / "tiny.onnx"
    if not onnx_path.is_file():
        run, data = train_tiny_run(base)
        export(run, onnx_path, data)
    return onnx_path


@pytest.fixture(scope="module")
def model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tiny_model(tmp_path_factory)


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
