"""What a trained model predicts on normalised windows: bin probabilities, distances,
and the accuracy figures of a training curve's points."""

from __future__ import annotations

import numpy as np
import torch

from host.learning.calibration import softmax
from host.learning.dataset import DistanceBins

PREDICT_BATCH = 4096


def predict_probabilities(model: torch.nn.Module, x_norm: np.ndarray) -> np.ndarray:
    """(M, B) softmax of the model's logits."""
    model.eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(x_norm), PREDICT_BATCH):
            out.append(softmax(model(torch.from_numpy(x_norm[i:i + PREDICT_BATCH])).numpy()))
    return np.concatenate(out) if out else np.zeros((0, 0))


def predict_distance(model: torch.nn.Module, x_norm: np.ndarray,
                     bins: DistanceBins) -> np.ndarray:
    """The centre of each window's arg-max bin, in metres."""
    model.eval()
    labels = []
    with torch.no_grad():
        for i in range(0, len(x_norm), PREDICT_BATCH):
            labels.append(model(torch.from_numpy(x_norm[i:i + PREDICT_BATCH])).argmax(1).numpy())
    return bins.centre(np.concatenate(labels)) if labels else np.zeros(0)


def eval_point(model: torch.nn.Module, x_test: np.ndarray, y_test: np.ndarray,
                bins: DistanceBins, iteration: int) -> dict[str, float]:
    pred = predict_distance(model, x_test, bins)
    true_bin, pred_bin = bins.label(y_test), bins.label(pred)
    width_cm = bins.width_m * 100
    return {"iteration": iteration,
            "bin_accuracy": float(np.mean(true_bin == pred_bin)),
            "e_cm": float(np.mean(np.abs(true_bin - pred_bin) * width_cm + width_cm / 2)),
            "mae_cm": float(np.mean(np.abs(pred - y_test)) * 100)}
