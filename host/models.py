"""The paper's three classifiers (Table I defaults) and our honest-best model.

Every model takes a batch of normalised RSSI windows, shape (batch, W, N) float32,
and returns logits over the distance bins, shape (batch, n_bins). The paper's
models see raw RSSI only. `build_model(name, **kwargs)` rebuilds any of them from
the name and keyword arguments saved in a checkpoint.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

DEFAULT_WINDOW = 20
DEFAULT_NODES = 5
DEFAULT_BINS = 30


def xavier_init(module: nn.Module) -> None:
    """Xavier-uniform weights and zero biases, as the paper initialises its networks."""
    for name, param in module.named_parameters():
        if param.dim() >= 2:
            nn.init.xavier_uniform_(param)
        elif "bias" in name:
            nn.init.zeros_(param)


class FCN(nn.Module):
    """Fully connected: the flattened window through hidden layers (64, 128) to the bins."""

    def __init__(self, window: int = DEFAULT_WINDOW, n_nodes: int = DEFAULT_NODES,
                 n_bins: int = DEFAULT_BINS, hidden: tuple[int, ...] = (64, 128)) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Flatten()]
        width = window * n_nodes
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, n_bins))
        self.net = nn.Sequential(*layers)
        xavier_init(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class CNN(nn.Module):
    """The window as a W × N image: convs (8, 16), max-pool, dropout, convs (32, 32, 64).

    The paper gives filter counts, the 3 × 3 kernels and pool size and the dropout
    keep probability (0.75); 'same' padding and a pool stride of 2 are our choices,
    since a 5-node-wide image cannot survive unpadded 3 × 3 convolutions.
    """

    def __init__(self, window: int = DEFAULT_WINDOW, n_nodes: int = DEFAULT_NODES,
                 n_bins: int = DEFAULT_BINS, filters_before_pool: tuple[int, ...] = (8, 16),
                 filters_after_pool: tuple[int, ...] = (32, 32, 64), kernel: int = 3,
                 pool: int = 3, pool_stride: int = 2, keep_prob: float = 0.75) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        channels = 1
        for f in filters_before_pool:
            layers += [nn.Conv2d(channels, f, kernel, padding=kernel // 2), nn.ReLU()]
            channels = f
        layers += [nn.MaxPool2d(pool, stride=pool_stride, padding=pool // 2),
                   nn.Dropout(1.0 - keep_prob)]
        for f in filters_after_pool:
            layers += [nn.Conv2d(channels, f, kernel, padding=kernel // 2), nn.ReLU()]
            channels = f
        self.features = nn.Sequential(*layers)
        with torch.no_grad():
            flat = self.features(torch.zeros(1, 1, window, n_nodes)).numel()
        self.head = nn.Linear(flat, n_bins)
        xavier_init(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x.unsqueeze(1)).flatten(1))


class LSTM(nn.Module):
    """Stacked LSTM (64, 128 cells); the last step's state through FC 64 → 32 (ReLU) → bins."""

    def __init__(self, window: int = DEFAULT_WINDOW, n_nodes: int = DEFAULT_NODES,
                 n_bins: int = DEFAULT_BINS, cells: tuple[int, ...] = (64, 128),
                 hidden: tuple[int, ...] = (64, 32)) -> None:
        super().__init__()
        del window  # any length works; kept in the signature so every model builds alike
        self.rnns = nn.ModuleList()
        width = n_nodes
        for c in cells:
            self.rnns.append(nn.LSTM(width, c, batch_first=True))
            width = c
        layers: list[nn.Module] = []
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, n_bins))
        self.head = nn.Sequential(*layers)
        xavier_init(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for rnn in self.rnns:
            x, _ = rnn(x)
        return self.head(x[:, -1, :])


class ContextRidge(nn.Module):
    """Ridge regression on multi-scale running means of each node, as a bin classifier.

    Features per node: the last value and the mean over the last k ticks for each k in
    `contexts` (the longest must fit the window). The regression is fitted in closed
    form (`fit_closed_form`), with the estimate shrunk towards the training mean by
    the ridge penalty. Logits are minus the squared distance, in bin widths, from the
    estimate to each bin centre, so the arg-max is the nearest bin and a softmax gives
    a soft confidence; the output contract is the same as the paper's models.
    """

    closed_form = True

    def __init__(self, window: int = DEFAULT_WINDOW, n_nodes: int = DEFAULT_NODES,
                 n_bins: int = DEFAULT_BINS, contexts: tuple[int, ...] = (5, 20),
                 ridge: float = 10.0) -> None:
        super().__init__()
        if max(contexts) > window:
            raise ValueError(f"context {max(contexts)} ticks is longer than the window {window}")
        self.contexts = tuple(int(c) for c in contexts)
        self.ridge = float(ridge)
        n_features = n_nodes * (1 + len(self.contexts))
        self.register_buffer("feature_mean", torch.zeros(n_features))
        self.register_buffer("feature_std", torch.ones(n_features))
        self.register_buffer("weight", torch.zeros(n_features))
        self.register_buffer("bias", torch.zeros(()))
        self.register_buffer("centres", torch.linspace(0.0, 1.0, n_bins))
        self.register_buffer("bin_width", torch.ones(()))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        parts = [x[:, -1, :]] + [x[:, -c:, :].mean(dim=1) for c in self.contexts]
        return torch.cat(parts, dim=1)

    def distance(self, x: torch.Tensor) -> torch.Tensor:
        f = (self.features(x) - self.feature_mean) / self.feature_std
        return f @ self.weight + self.bias

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        d = self.distance(x)
        return -(((d.unsqueeze(1) - self.centres) / self.bin_width) ** 2)

    def fit_closed_form(self, x: torch.Tensor, y_m: np.ndarray, centres: np.ndarray) -> None:
        """Fit the ridge weights on normalised training windows `x` and labels `y_m`."""
        with torch.no_grad():
            f = self.features(x).double().numpy()
        mean, std = f.mean(axis=0), np.maximum(f.std(axis=0), 1e-6)
        z = (f - mean) / std
        y_mean = float(np.mean(y_m))
        gram = z.T @ z + self.ridge * np.eye(z.shape[1])
        w = np.linalg.solve(gram, z.T @ (np.asarray(y_m) - y_mean))
        as_t = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
        self.feature_mean.copy_(as_t(mean))
        self.feature_std.copy_(as_t(std))
        self.weight.copy_(as_t(w))
        self.bias.copy_(as_t(y_mean))
        self.centres.copy_(as_t(centres))
        self.bin_width.copy_(as_t(centres[1] - centres[0] if len(centres) > 1 else 1.0))


MODELS: dict[str, type[nn.Module]] = {
    "fcn": FCN,
    "cnn": CNN,
    "lstm": LSTM,
    "ctxridge": ContextRidge,
}


def build_model(name: str, **kwargs: Any) -> nn.Module:
    """A fresh model by name; tuple-valued kwargs may arrive as lists (from JSON)."""
    try:
        cls = MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r} (have: {', '.join(MODELS)})") from None
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()}
    return cls(**kwargs)
