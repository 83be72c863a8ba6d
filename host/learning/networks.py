"""The paper's three classifiers with its Table I defaults: FCN, CNN and LSTM.

They see the window of raw (normalised) RSSI and are fitted by gradient steps.
"""

from __future__ import annotations

import torch
from torch import nn

from host.core.defaults import N_BINS, N_NODES, WINDOW_TICKS
from host.learning.model_kind import DistanceNet, relu_mlp, xavier_init


class FCN(DistanceNet):
    """Fully connected: the flattened window through hidden layers (64, 128) to the bins."""

    def __init__(self, window: int = WINDOW_TICKS, n_nodes: int = N_NODES,
                 n_bins: int = N_BINS, hidden: tuple[int, ...] = (64, 128)) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Flatten(), *relu_mlp(window * n_nodes, hidden, n_bins))
        xavier_init(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class CNN(DistanceNet):
    """The window as a W × N image: convs (8, 16), max-pool, dropout, convs (32, 32, 64).

    The paper gives filter counts, the 3 × 3 kernels and pool size and the dropout
    keep probability (0.75); 'same' padding and a pool stride of 2 are our choices,
    since a 5-node-wide image cannot survive unpadded 3 × 3 convolutions.
    """

    def __init__(self, window: int = WINDOW_TICKS, n_nodes: int = N_NODES,
                 n_bins: int = N_BINS, filters_before_pool: tuple[int, ...] = (8, 16),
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


class LSTM(DistanceNet):
    """Stacked LSTM (64, 128 cells); the last step's state through FC 64 → 32 (ReLU) → bins."""

    def __init__(self, window: int = WINDOW_TICKS, n_nodes: int = N_NODES,
                 n_bins: int = N_BINS, cells: tuple[int, ...] = (64, 128),
                 hidden: tuple[int, ...] = (64, 32)) -> None:
        super().__init__()
        del window  # any length works; kept in the signature so every model builds alike
        self.rnns = nn.ModuleList()
        width = n_nodes
        for c in cells:
            self.rnns.append(nn.LSTM(width, c, batch_first=True))
            width = c
        self.head = nn.Sequential(*relu_mlp(width, hidden, n_bins))
        xavier_init(self)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for rnn in self.rnns:
            x, _ = rnn(x)
        return self.head(x[:, -1, :])
