"""A training run's checkpoint, read into the network and the model's metadata."""

from __future__ import annotations

import importlib.metadata
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import onnxruntime
import torch
from torch import nn

from export.graph import OPSET
from host.core.errors import InputError, WifiDistanceError
from host.estimation.model_input import ModelInput
from host.learning.checkpoint import CONFIG_FILE
from host.runtime.onnx_model import ModelMetadata, one_line


class ExportError(WifiDistanceError, RuntimeError):
    """Export cannot go on; str() is a one-line reason."""


class ParityError(ExportError):
    """The exported graph disagrees with PyTorch: nothing is written (exit status 1)."""

    exit_status = 1


@dataclass
class TrainedRun:
    """What export needs from a run directory."""

    path: Path
    network: nn.Module
    meta: ModelMetadata
    config: dict[str, Any]


def _jsonable(value: Any) -> Any:
    """Checkpoint values (tensors, numpy scalars) as plain JSON types."""
    return json.loads(json.dumps(value, default=lambda v: np.asarray(v).tolist()))


def _versions() -> dict[str, str]:
    from host.link.protocol import PROTOCOL_VERSION

    try:
        package = importlib.metadata.version("wifi-distance")
    except importlib.metadata.PackageNotFoundError:
        package = "unknown"
    return {"torch": torch.__version__, "onnx": onnx.__version__,
            "onnxruntime": onnxruntime.__version__, "package": package,
            "wire_protocol": str(PROTOCOL_VERSION), "opset": str(OPSET)}


def _model_input(ckpt: dict[str, Any], run_dir: Path) -> ModelInput:
    """The run's input record (ModelInput.from_file_fields: checkpoint "model_input", or
    in a checkpoint written before it was one record, its fields flat)."""
    try:
        return ModelInput.from_file_fields(ckpt)
    except InputError as exc:
        raise ExportError(f"{run_dir}: {exc}") from None


def load_run(run_dir: Path) -> TrainedRun:
    from host.learning.checkpoint import load_checkpoint

    # A CheckpointError (bad input, exit 2) names the file; nothing is unpickled.
    network, ckpt = load_checkpoint(run_dir)
    config_path = run_dir / CONFIG_FILE
    config: dict[str, Any] = {}
    if config_path.is_file():
        try:
            config = json.loads(config_path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ExportError(f"{config_path}: not valid JSON ({one_line(exc, 100)})") from None
        if not isinstance(config, dict):
            raise ExportError(f"{config_path}: not a JSON object")
    try:
        node_ids = [int(i) for i in ckpt["node_ids"]]
        bin_edges = [float(e) for e in np.asarray(ckpt["bin_edges"], dtype=float).ravel()]
    except (TypeError, ValueError) as exc:
        raise ExportError(f"{run_dir}: node_ids or bin_edges are not numbers "
                          f"({one_line(exc, 100)})") from None
    metrics = _jsonable(ckpt.get("metrics", {}))
    meta = ModelMetadata(
        window=int(ckpt["window"]),
        node_ids=node_ids,
        node_roles=[str(r) for r in ckpt["node_roles"]],
        tick_s=float(ckpt["tick_s"]),
        bin_edges_m=bin_edges,
        model_name=str(ckpt["model_name"]),
        model_kwargs=_jsonable(ckpt["model_kwargs"]),
        data_fingerprint=str(ckpt.get("data_fingerprint", "")),
        protocol=str(ckpt.get("protocol", "")),
        metrics=metrics,
        norm_mean=[float(v) for v in np.asarray(ckpt["norm_mean"]).ravel()],
        norm_std=[float(v) for v in np.asarray(ckpt["norm_std"]).ravel()],
        versions=_versions(),
        tracking=_jsonable(ckpt.get("calibration", {})),
        model_input=_model_input(ckpt, run_dir),
        heading_corrected=bool(ckpt.get("heading_corrected", False)),
    )
    meta.validate()
    return TrainedRun(path=run_dir, network=network, meta=meta, config=config)
