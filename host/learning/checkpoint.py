"""The run directory: checkpoint, configuration and metrics of one training run."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from host.learning.dataset import SessionSeries, fingerprint
from host.learning.models import build_model
from host.learning.training import ProtocolResult

CHECKPOINT_FILE = "checkpoint.pt"
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.json"


def checkpoint_dict(result: ProtocolResult, series: list[SessionSeries],
                    metrics: dict[str, Any]) -> dict[str, Any]:
    fold = result.final
    cfg = result.config
    return {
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
        "reference_settle_s": float(cfg.reference_settle_s),
        "recipe": cfg.name,
    }


def load_checkpoint(run_dir: Path | str) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The run's model (eval mode, weights loaded) and its checkpoint dict."""
    path = Path(run_dir) / CHECKPOINT_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no {CHECKPOINT_FILE}")
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    model = build_model(ckpt["model_name"], **ckpt["model_kwargs"])
    model.load_state_dict(ckpt["state_dict"])
    model.eval()
    return model, ckpt


def save_run(run_dir: Path, result: ProtocolResult, series: list[SessionSeries],
             metrics: dict[str, Any], plots: bool = True) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.save(checkpoint_dict(result, series, metrics), run_dir / CHECKPOINT_FILE)
    (run_dir / CONFIG_FILE).write_text(json.dumps(asdict(result.config), indent=2) + "\n")
    (run_dir / METRICS_FILE).write_text(json.dumps(metrics, indent=2) + "\n")
    if plots:
        from host.learning.plots import write_plots

        write_plots(run_dir, result, metrics)
