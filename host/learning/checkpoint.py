"""The run directory: checkpoint, configuration and metrics of one training run.

A checkpoint is two files that cannot carry code: `weights.safetensors` (the
network's tensors, safetensors format) and `checkpoint.json` (everything else:
model name and keyword arguments, normalisation, bins, node layout, tick
period, provenance, metrics; plain JSON). Nothing is unpickled. Run directories
written before this format hold a `checkpoint.pt`; it is read with
`torch.load(weights_only=True)`, which refuses any object that is not plain
tensors, numbers, strings, lists and dicts (without running it).
"""

from __future__ import annotations

import json
import math
import os
import pickle
import re
import warnings
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from host.core.errors import InputError, one_line, read_json_file
from host.learning.dataset import SessionSeries, fingerprint
from host.learning.models import build_model
from host.learning.results import ProtocolResult

CHECKPOINT_FILE = "checkpoint.json"
WEIGHTS_FILE = "weights.safetensors"
LEGACY_CHECKPOINT_FILE = "checkpoint.pt"  # torch.save dicts of earlier versions
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.json"
CHECKPOINT_FORMAT = 1

# Keys every checkpoint holds, with the JSON type each must have.
_REQUIRED: dict[str, type | tuple[type, ...]] = {
    "model_name": str, "model_kwargs": dict, "norm_mean": list, "norm_std": list,
    "bin_edges": list, "window": int, "node_ids": list, "node_roles": list,
    "tick_s": (int, float)}


class CheckpointError(InputError):
    """A run directory whose checkpoint cannot be used (or must not be loaded)."""


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as JSON types."""
    return json.loads(json.dumps(value, default=lambda v: np.asarray(v).tolist()))


def checkpoint_dict(result: ProtocolResult, series: list[SessionSeries],
                    metrics: dict[str, Any]) -> dict[str, Any]:
    fold = result.final
    cfg = result.config
    return {
        "format": CHECKPOINT_FORMAT,
        "model_name": cfg.model,
        "model_kwargs": dict(fold.model.build_kwargs),
        "state_dict": fold.model.state_dict(),
        "norm_mean": [float(v) for v in fold.normaliser.mean],
        "norm_std": [float(v) for v in fold.normaliser.std],
        "bin_edges": [float(v) for v in fold.bins.edges],
        "window": result.windows.window,
        "node_ids": list(series[0].node_ids),
        "node_roles": list(series[0].node_roles),
        "tick_s": float(np.median([s.tick_s for s in series])),
        "data_fingerprint": fingerprint(series),
        "protocol": cfg.protocol,
        "fold": fold.split.description,
        "metrics": metrics["overall"],
        "missing_rssi": "forward-filled per node; windows with a NaN left are dropped",
        # the tracker's settings and the temperatures fitted on held-out folds
        # (host.learning.calibration); inputs relative to the references' level if > 0
        "calibration": dict(result.calibration),
        "model_input": asdict(cfg.model_input),  # how the network's input was made
        # the target's column was corrected for the robot's heading (host.learning.heading)
        "heading_corrected": bool(result.windows.heading_corrected),
        "recipe": cfg.name,
    }


def write_checkpoint(run_dir: Path, ckpt: dict[str, Any]) -> None:
    """`weights.safetensors` + `checkpoint.json`, each written and renamed into place."""
    from safetensors.torch import save_file

    run_dir.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().cpu().contiguous().clone() for k, v in ckpt["state_dict"].items()}
    meta = _plain({k: v for k, v in ckpt.items() if k != "state_dict"})
    weights_tmp = run_dir / (WEIGHTS_FILE + ".tmp")
    save_file(tensors, str(weights_tmp), metadata={"format": str(CHECKPOINT_FORMAT)})
    os.replace(weights_tmp, run_dir / WEIGHTS_FILE)
    meta_tmp = run_dir / (CHECKPOINT_FILE + ".tmp")
    meta_tmp.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    os.replace(meta_tmp, run_dir / CHECKPOINT_FILE)


def has_checkpoint(run_dir: Path | str) -> bool:
    run_dir = Path(run_dir)
    return (run_dir / CHECKPOINT_FILE).is_file() or (run_dir / LEGACY_CHECKPOINT_FILE).is_file()


def _read_current(run_dir: Path) -> dict[str, Any]:
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    path = run_dir / CHECKPOINT_FILE
    meta = read_json_file(path, CheckpointError)
    if not isinstance(meta, dict):
        raise CheckpointError(f"holds a JSON {type(meta).__name__}, not an object", path)
    fmt = meta.get("format", CHECKPOINT_FORMAT)
    if not isinstance(fmt, int) or fmt > CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint format {fmt!r} is not one this tool reads "
                              f"(<= {CHECKPOINT_FORMAT})", path)
    weights = run_dir / WEIGHTS_FILE
    if not weights.is_file():
        raise CheckpointError(f"no {WEIGHTS_FILE} beside {CHECKPOINT_FILE}", run_dir)
    try:
        meta["state_dict"] = load_file(str(weights), device="cpu")
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"not a safetensors file ({one_line(exc, 120)})",
                              weights) from None
    return meta


def _read_legacy(run_dir: Path) -> dict[str, Any]:
    path = run_dir / LEGACY_CHECKPOINT_FILE
    try:
        # weights_only: the unpickler accepts tensors and plain containers only, and
        # refuses anything else before constructing it (no __reduce__ is ever called).
        with warnings.catch_warnings():  # its note on pickle protocols is not the user's
            warnings.simplefilter("ignore", UserWarning)
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(exc))
        what = f" ({found.group(1)})" if found else ""
        raise CheckpointError("refused: holds objects other than tensors and plain "
                              f"values{what}, which could run code; nothing was run",
                              path) from None
    except Exception as exc:  # noqa: BLE001 - junk makes the unpickler raise anything
        raise CheckpointError(f"not a checkpoint ({one_line(exc, 120)})", path) from None
    if not isinstance(ckpt, dict):
        raise CheckpointError(f"holds a {type(ckpt).__name__}, not a checkpoint dict", path)
    return ckpt


def read_checkpoint(run_dir: Path | str) -> dict[str, Any]:
    """The checkpoint dict of a run directory (state_dict as tensors), checked."""
    run_dir = Path(run_dir)
    if (run_dir / CHECKPOINT_FILE).is_file():
        ckpt, path = _read_current(run_dir), run_dir / CHECKPOINT_FILE
    elif (run_dir / LEGACY_CHECKPOINT_FILE).is_file():
        ckpt, path = _read_legacy(run_dir), run_dir / LEGACY_CHECKPOINT_FILE
    else:
        raise CheckpointError(f"no {CHECKPOINT_FILE} (not a training run directory)",
                              run_dir)
    missing = [k for k in (*_REQUIRED, "state_dict") if k not in ckpt]
    if missing:
        raise CheckpointError(f"missing {', '.join(missing)}", path)
    for key, kind in _REQUIRED.items():
        if not isinstance(ckpt[key], kind) or isinstance(ckpt[key], bool):
            raise CheckpointError(f"{key} is a {type(ckpt[key]).__name__}, expected "
                                  f"{getattr(kind, '__name__', 'a number')}", path)
    state = ckpt["state_dict"]
    if not isinstance(state, dict) or not all(
            isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
        raise CheckpointError("state_dict is not a mapping of names to tensors", path)
    n = len(ckpt["node_ids"])
    if ckpt["window"] < 1 or n < 1 or len(ckpt["node_roles"]) != n:
        raise CheckpointError(f"window {ckpt['window']} and {n} node ids / "
                              f"{len(ckpt['node_roles'])} roles do not make a layout", path)
    for key in ("norm_mean", "norm_std"):
        values = ckpt[key]
        if len(values) != n or not all(isinstance(v, (int, float)) and math.isfinite(v)
                                       for v in values):
            raise CheckpointError(f"{key} must be {n} finite numbers", path)
    if not (math.isfinite(ckpt["tick_s"]) and ckpt["tick_s"] > 0):
        raise CheckpointError(f"tick_s={ckpt['tick_s']!r} is not a positive number", path)
    return ckpt


def load_checkpoint(run_dir: Path | str) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The run's model (eval mode, weights loaded) and its checkpoint dict."""
    run_dir = Path(run_dir)
    ckpt = read_checkpoint(run_dir)
    try:
        model = build_model(ckpt["model_name"], **ckpt["model_kwargs"])
        model.load_state_dict(ckpt["state_dict"])
    except (InputError, RuntimeError, TypeError, ValueError) as exc:
        raise CheckpointError(f"cannot rebuild the network ({one_line(exc, 160)})",
                              run_dir) from None
    model.eval()
    return model, ckpt


def save_run(run_dir: Path, result: ProtocolResult, series: list[SessionSeries],
             metrics: dict[str, Any], plots: bool = True) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    write_checkpoint(run_dir, checkpoint_dict(result, series, metrics))
    (run_dir / CONFIG_FILE).write_text(json.dumps(asdict(result.config), indent=2) + "\n")
    (run_dir / METRICS_FILE).write_text(json.dumps(metrics, indent=2) + "\n")
    if plots:
        from host.learning.plots import write_plots

        write_plots(run_dir, result, metrics)
