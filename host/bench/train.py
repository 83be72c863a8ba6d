"""Benchmark: what training costs on this machine, and how near its bound it runs.

    python -m host.bench train                       # every part (about 10 minutes)
    python -m host.bench train --parts iterations    # the iteration table alone (a minute)
    python -m host.bench train --parts default --data ../shared/datasets/sankhe2019

Parts:
- iterations: for each network architecture the repository trains (the paper's LSTM,
  CNN and FCN at host.train's defaults, and the shipped LSTM of 32 + 64 cells at the
  shipped recipe's batch and thread count), one iteration's time (host.learning.pace,
  the measurement host.train's estimate is read from), its FLOP count, the same
  machine's dense-matmul rate at the same thread count in the same run, and the
  iteration's time over its bound (FLOPs / matmul rate; at most 2 passes);
- kernels: the paper's LSTM iteration three ways on the same windows, beside the same
  bound: with oneDNN's fused LSTM kernels (what PyTorch runs here by default), with
  PyTorch's own kernels, and under bfloat16 autocast (a different arithmetic, shown with
  the bfloat16 matmul rate too, since its own bound is that one);
- products: the paper's LSTM iteration split into its matrix products, each timed
  alone at its own shape (host.learning.pace.lstm_products), beside the dense (N x N)
  bound: what the products cost at the shapes a 20-step recurrence of batch 1024 has,
  and what the iteration spends outside them (the gates' element-wise work);
- release: `make model`'s pipeline (host.release.shipped.build, the shipped recipe)
  into a temporary directory, each stage's wall time;
- default: the default recipe (host.train with no --model) under `blocked` on --data,
  each stage's wall time.

The load average is printed before and after: on a shared machine the times are that
minute's, not the machine's.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from host.core.cli import make_parser, positive_int
from host.learning.config import TrainConfig, default_config
from host.learning.dataset import make_windows
from host.learning.models import build_model
from host.learning.pace import Product, iteration_pace, lstm_products, training_flops
from host.learning.preparation import load_series, model_series
from host.learning.protocol import run_protocol, summarise
from host.learning.training import set_determinism

PARTS = ("iterations", "kernels", "products", "release", "default")
BOUND_FACTOR = 2.0  # an iteration within 2x its dense-matmul bound passes
MATMUL_N = 1024  # the matmul timed: (N x N) @ (N x N), float32
DEFAULT_DATA = Path("../shared/datasets/sankhe2019")


@dataclass(frozen=True)
class Architecture:
    label: str
    model: str
    kwargs: dict
    batch: int
    threads: int


def architectures() -> list[Architecture]:
    """The networks host.train offers at its defaults, and the shipped recipe's LSTM."""
    from host.release.recipe import load_recipe

    d = TrainConfig()
    shipped = load_recipe().train
    return [Architecture("lstm (paper 64+128)", "lstm", {}, d.batch_size, d.threads),
            Architecture("cnn (paper)", "cnn", {}, d.batch_size, d.threads),
            Architecture("fcn (paper)", "fcn", {}, d.batch_size, d.threads),
            Architecture("lstm (shipped " + "+".join(map(str, shipped.model_kwargs["cells"]))
                         + ")", "lstm", dict(shipped.model_kwargs), shipped.batch_size,
                         shipped.threads)]


class MatmulClock:
    """A dense (m x k) @ (k x n), by default float32 (N x N) @ (N x N), timed once per
    call; `seconds` is the median call's time and `rate` its FLOP/s."""

    def __init__(self, dtype: torch.dtype = torch.float32,
                 shape: tuple[int, int, int] = (MATMUL_N, MATMUL_N, MATMUL_N)) -> None:
        m, k, n = shape
        self.flops = 2 * m * k * n
        self.a = torch.randn(m, k).to(dtype)
        self.b = torch.randn(k, n).to(dtype)
        self.a @ self.b  # warm-up: the thread pool and the caches
        self.times: list[float] = []

    def __call__(self) -> None:
        with torch.autocast("cpu", enabled=False):  # its own dtype, inside autocast too
            start = time.perf_counter()
            self.a @ self.b
            self.times.append(time.perf_counter() - start)

    @property
    def seconds(self) -> float:
        return float(np.median(self.times))

    @property
    def rate(self) -> float:
        return self.flops / self.seconds


def _probe(arch: Architecture, rng: np.random.Generator) -> tuple[torch.nn.Module, np.ndarray]:
    """The architecture's network (torch seed 0) and `arch.batch` windows of plausible dBm
    at its thread count: what an iteration is timed on."""
    torch.set_num_threads(arch.threads)
    torch.manual_seed(0)
    model = build_model(arch.model, window=20, n_nodes=5, n_bins=30, **arch.kwargs)
    return model, (-60 + 5 * rng.standard_normal((arch.batch, 20, 5))).astype(np.float32)


def iteration_rows(names: list[str] | None, timed: int) -> list[str]:
    rng = np.random.default_rng(0)
    out = [f"{'architecture':22} {'batch':>5} {'thr':>3} {'GFLOP/it':>9} {'s/it':>8} "
           f"{'matmul GFLOP/s':>14} {'bound s':>8} {'x bound':>7} {'ok':>3} "
           f"{'3000 it':>9}"]
    for arch in architectures():
        if names and arch.model not in names:
            continue
        model, x = _probe(arch, rng)
        flops = training_flops(model, x, 30)
        matmul = MatmulClock()  # at the same thread count, between the timed iterations
        pace = iteration_pace(model, x, 30, arch.batch, iterations=timed, between=matmul)
        rate = matmul.rate
        bound = flops / rate
        ratio = pace.seconds / bound
        out.append(f"{arch.label:22} {arch.batch:5d} {arch.threads:3d} {flops / 1e9:9.3f} "
                   f"{pace.seconds:8.4f} {rate / 1e9:14.1f} {bound:8.4f} {ratio:7.2f} "
                   f"{'yes' if ratio <= BOUND_FACTOR else 'NO':>3} "
                   f"{pace.seconds * 3000:8.0f}s")
    return out


@contextlib.contextmanager
def _without_onednn() -> Iterator[None]:
    """PyTorch's own kernels: oneDNN off (its flags() warns about a GPU feature, here
    irrelevant, on every use)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="TF32 acceleration on top of oneDNN")
        with torch.backends.mkldnn.flags(enabled=False):
            yield


KERNELS: dict[str, Callable[[], AbstractContextManager[object]]] = {
    "oneDNN fused LSTM (default)": contextlib.nullcontext,
    "PyTorch's own LSTM kernels": _without_onednn,
    "bfloat16 autocast": lambda: torch.autocast("cpu", dtype=torch.bfloat16),
}


def kernel_rows(timed: int, batch: int | None = None) -> list[str]:
    """The paper's LSTM iteration under each of KERNELS, against the float32 bound
    (`batch`: instead of host.train's)."""
    arch = architectures()[0]
    if batch is not None:
        arch = replace(arch, batch=batch)
    model, x = _probe(arch, np.random.default_rng(0))
    flops = training_flops(model, x, 30)
    out = [f"{arch.label}, batch {arch.batch}, {arch.threads} threads, "
           f"{flops / 1e9:.3f} GFLOP an iteration",
           f"{'kernels':30} {'s/it':>8} {'fp32 matmul GFLOP/s':>19} {'x fp32 bound':>12}"]
    for label, context in KERNELS.items():
        matmul = MatmulClock()
        with context():
            pace = iteration_pace(model, x, 30, arch.batch, iterations=timed, between=matmul)
        out.append(f"{label:30} {pace.seconds:8.4f} {matmul.rate / 1e9:19.1f} "
                   f"{pace.seconds * matmul.rate / flops:12.2f}")
    bf16 = MatmulClock(torch.bfloat16)
    for _ in range(timed):
        bf16()
    out.append(f"bfloat16 matmul at the same threads: {bf16.rate / 1e9:.1f} GFLOP/s")
    return out


def _product_seconds(product: Product, timed: int) -> float:
    """The median time of one of `product` alone (float32, random operands)."""
    clock = MatmulClock(shape=(product.m, product.k, product.n))
    for _ in range(timed):
        clock()
    return clock.seconds


def product_rows(timed: int, batch: int | None = None) -> list[str]:
    """The paper's LSTM iteration against its products timed at their own shapes and
    against the dense bound (`batch`: instead of host.train's)."""
    arch = architectures()[0]
    if batch is not None:
        arch = replace(arch, batch=batch)
    model, x = _probe(arch, np.random.default_rng(0))
    flops = training_flops(model, x, 30)
    matmul = MatmulClock()
    pace = iteration_pace(model, x, 30, arch.batch, iterations=timed, between=matmul)
    products = lstm_products(model, arch.batch, x.shape[1])
    out = [f"{arch.label}, batch {arch.batch}, {arch.threads} threads: its products alone",
           f"{'layer':>5} {'product':26} {'m x k x n':>18} {'count':>5} {'ms':>8} "
           f"{'GFLOP/s':>8}"]
    spent = 0.0
    for product in products:
        seconds = _product_seconds(product, max(timed, 5)) * product.count
        spent += seconds
        out.append(f"{product.layer:5d} {product.name:26} "
                   f"{f'{product.m}x{product.k}x{product.n}':>18} {product.count:5d} "
                   f"{seconds * 1e3:8.2f} {product.flops / seconds / 1e9:8.1f}")
    # what the FLOP counter sees besides the LSTM (the head), at the dense rate
    rest = (flops - sum(p.flops for p in products)) / matmul.rate
    shaped = spent + rest
    bound = flops / matmul.rate
    out += [f"dense bound {bound * 1e3:.1f} ms ({flops / 1e9:.3f} GFLOP at "
            f"{matmul.rate / 1e9:.1f} GFLOP/s); the products at their own shapes "
            f"{shaped * 1e3:.1f} ms ({shaped / bound:.2f}x the bound)",
            f"the iteration {pace.seconds * 1e3:.1f} ms: {pace.seconds / bound:.2f}x the "
            f"bound, {pace.seconds / shaped:.2f}x its products; outside them "
            f"{(pace.seconds - shaped) * 1e3:.1f} ms"]
    return out


def release_rows() -> list[str]:
    """make model's pipeline in a temporary directory, its stages' wall times."""
    from host.release.recipe import load_recipe
    from host.release.shipped import build

    with tempfile.TemporaryDirectory(prefix="bench-release-") as tmp:
        card = build(load_recipe(), Path(tmp) / "lstm.onnx", Path(tmp) / "work",
                     progress=False)
    t = card["timings"]
    return [f"make model ({t['jobs']} jobs): " + ", ".join(
        f"{k.removesuffix('_s')} {v:.1f} s" for k, v in t.items() if k.endswith("_s"))]


def default_rows(data: Path) -> list[str]:
    """The default recipe under blocked on `data`, its stages' wall times."""
    start = time.monotonic()
    series = load_series(data, TrainConfig())
    cfg = default_config(float(np.median([s.tick_s for s in series])), refit=True)
    set_determinism(cfg.seed, cfg.threads)
    windows = make_windows(model_series(series, cfg), cfg.window)
    loaded = time.monotonic()
    result = run_protocol(windows, cfg, progress=False)
    folds = time.monotonic()
    summarise(result, cfg.seed)
    done = time.monotonic()
    t = result.timings
    return [f"default recipe, blocked, {len(windows)} windows of {data}: windows "
            f"{loaded - start:.1f} s, fit {t['fit_s']:.1f} s ({len(result.folds)} folds + "
            f"refit), calibrate {t['calibrate_s']:.1f} s, summary {done - folds:.1f} s, "
            f"total {done - start:.1f} s"]


def main(argv: list[str] | None = None) -> int:
    p = make_parser("host.bench train", __doc__)
    p.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    p.add_argument("--models", nargs="+", default=None,
                   help="iterations: only these models (lstm, cnn, fcn)")
    p.add_argument("--iterations", type=int, default=8,
                   help="iterations: timed iterations per architecture (median)")
    p.add_argument("--kernel-batch", type=positive_int, default=None,
                   help="kernels and products: the batch (None: host.train's, as the "
                        "iteration table)")
    p.add_argument("--data", type=Path, default=DEFAULT_DATA,
                   help="default: the sessions the default recipe trains on")
    args = p.parse_args(argv)
    print(f"train benchmark, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f} before")
    if "iterations" in args.parts:
        print("\n".join(iteration_rows(args.models, max(1, args.iterations))))
    if "kernels" in args.parts:
        print("\n".join(kernel_rows(max(1, args.iterations), args.kernel_batch)))
    if "products" in args.parts:
        print("\n".join(product_rows(max(1, args.iterations), args.kernel_batch)))
    if "release" in args.parts:
        print("\n".join(release_rows()))
    if "default" in args.parts:
        print("\n".join(default_rows(args.data)) if args.data.exists()
              else f"default recipe: skipped ({args.data}: no such directory)")
    print(f"load average {os.getloadavg()[0]:.2f} after")
    return 0
