"""One training iteration of the paper's LSTM two ways: nn.LSTM (oneDNN's fused kernels,
what host.train runs) and a hand-written cell of the same shape compiled by
torch.compile (docs/performance.md, "the iteration against its bound").

    PYTHONPATH=. python docs/scripts/lstm_compile_probe.py
"""
import time

import numpy as np
import torch

from host.learning.models import build_model
from host.learning.pace import iteration_pace

BATCH, WINDOW, NODES, BINS = 1024, 20, 5, 30


class Cell(torch.nn.Module):
    """One LSTM layer, its gates written out (what the compiler can fuse)."""

    def __init__(self, width: int, cells: int) -> None:
        super().__init__()
        self.ih, self.hh = torch.nn.Linear(width, 4 * cells), torch.nn.Linear(cells, 4 * cells,
                                                                               bias=False)
        self.cells = cells

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = c = x.new_zeros(x.shape[0], self.cells)
        pre, out = self.ih(x), []
        for t in range(x.shape[1]):
            i, f, g, o = (pre[:, t] + self.hh(h)).chunk(4, 1)
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
            h = torch.sigmoid(o) * torch.tanh(c)
            out.append(h)
        return torch.stack(out, 1)


class Written(torch.nn.Module):
    """The paper LSTM's shape: 64 then 128 cells, the last step through 64 -> 32 -> bins."""

    def __init__(self) -> None:
        super().__init__()
        self.first, self.second = Cell(NODES, 64), Cell(64, 128)
        self.head = torch.nn.Sequential(torch.nn.Linear(128, 64), torch.nn.ReLU(),
                                        torch.nn.Linear(64, 32), torch.nn.ReLU(),
                                        torch.nn.Linear(32, BINS))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.second(self.first(x))[:, -1])


def ms(model: torch.nn.Module, x: np.ndarray, timed: int = 12, warmup: int = 3) -> float:
    """host.learning.pace's iteration time (what host.train states), in milliseconds."""
    return iteration_pace(model, x, BINS, BATCH, iterations=timed, warmup=warmup).seconds * 1000


def main() -> None:
    torch.set_num_threads(2)
    torch.manual_seed(0)
    x = np.random.default_rng(0).normal(size=(BATCH, WINDOW, NODES)).astype(np.float32)
    paper = build_model("lstm", window=WINDOW, n_nodes=NODES, n_bins=BINS)
    print(f"nn.LSTM (oneDNN): {ms(paper, x):.1f} ms")
    written = Written()
    print(f"written cell, eager: {ms(written, x):.1f} ms")
    compiled = torch.compile(written)
    start = time.perf_counter()
    ms(compiled, x, timed=1, warmup=0)  # the first call compiles
    print(f"compiling: {time.perf_counter() - start:.1f} s")
    print(f"written cell, compiled: {ms(compiled, x):.1f} ms")


if __name__ == "__main__":
    main()
