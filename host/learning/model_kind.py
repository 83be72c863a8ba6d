"""What every distance model is to the code that trains it: one small interface.

A model takes a batch of normalised RSSI windows, shape (batch, W, N) float32, and
returns logits over the distance bins, shape (batch, n_bins). How it is fitted and
whether calibration may choose a mixing weight are its capabilities, declared by the
class (`capabilities`), so that training asks them instead of probing attributes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class Capabilities:
    """What a kind of model can do besides mapping windows to logits."""

    # Fitted in one solve on the training windows (`fit_closed_form`), not by gradient
    # steps: seconds to fit, so it can be refitted inside a fold (adaptation checks).
    closed_form: bool = False
    # A weighted mixture of component models (`components`, `mix`, `set_mixing_weight`)
    # whose weight the calibration chooses on held-out folds.
    mixture: bool = False


class DistanceNet(nn.Module):
    """The base of every model in host.learning.models.MODELS."""

    capabilities: ClassVar[Capabilities] = Capabilities()

    def __init__(self) -> None:
        super().__init__()
        # Every constructor argument (build_model fills it), so a checkpoint rebuilds
        # the same shape; a closed-form fit may add what it chose.
        self.build_kwargs: dict[str, Any] = {}
        # What a closed-form fit chose (nodes, contexts, penalty), for the run's metrics.
        self.selected: dict[str, Any] = {}

    def fit_closed_form(self, x: torch.Tensor, y_m: np.ndarray, centres: np.ndarray,
                        end_tick: np.ndarray | None = None) -> None:
        """Fit on normalised windows x with distances y_m and bin centres `centres`;
        `end_tick` (one time axis) keeps inner folds from straddling two sessions."""
        raise NotImplementedError(f"{type(self).__name__} is fitted by gradient steps")

    def components(self) -> tuple[DistanceNet, ...]:
        """A mixture's component models, in the order of `mix`'s weight; () otherwise."""
        return ()

    def mix(self, first_p: Any, second_p: Any, weight: float) -> Any:
        """A mixture's probabilities from its components' (arrays or tensors) at `weight`."""
        raise NotImplementedError(f"{type(self).__name__} is not a mixture")

    def set_mixing_weight(self, weight: float) -> None:
        """A mixture's weight, as the calibration chose it (kept in build_kwargs)."""
        raise NotImplementedError(f"{type(self).__name__} is not a mixture")


def xavier_init(module: nn.Module) -> None:
    """Xavier-uniform weights and zero biases, as the paper initialises its networks."""
    for name, param in module.named_parameters():
        if param.dim() >= 2:
            nn.init.xavier_uniform_(param)
        elif "bias" in name:
            nn.init.zeros_(param)


def relu_mlp(width: int, hidden: tuple[int, ...], n_out: int) -> list[nn.Module]:
    """Linear+ReLU per hidden size, then a linear output layer (logits)."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, n_out))
    return layers
