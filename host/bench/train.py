"""Benchmark: wall time to train the paper's configuration (3000 iterations × batch 1024).

    python -m host.bench train                      # the full LSTM run (minutes)
    python -m host.bench train --iterations 200     # shorter, extrapolated to 3000
    python -m host.bench train --data ../shared/datasets/sankhe2019/31-05_2_sorted.csv

The time of one iteration does not depend on the RSSI values, so without --data the
benchmark trains on random windows of the real data's shape (12,000 windows of
20 ticks × 5 nodes); with --data it trains on the real windows under the paper
protocol and also prints the test bin accuracy reached. A run shorter than the
paper's 3000 iterations is scaled up linearly and labelled "extrapolated".
"""

from __future__ import annotations

import time

import numpy as np

from host.core.cli import make_parser
from host.core.defaults import WINDOW_TICKS
from host.learning.config import TrainConfig
from host.learning.dataset import WindowSet
from host.learning.preparation import load_windows
from host.learning.splits import paper_split
from host.learning.training import set_determinism, train_fold

PAPER_ITERATIONS = 3000
TARGET_S = 15 * 60  # the product's target for the LSTM on the 2-core CCU


def synthetic_windows(n: int = 12000, window: int = WINDOW_TICKS, nodes: int = 5,
                      seed: int = 0) -> WindowSet:
    rng = np.random.default_rng(seed)
    x = (-60 + 5 * rng.standard_normal((n, window, nodes))).astype(np.float32)
    y = rng.uniform(0.8, 3.4, n)
    end = np.arange(n, dtype=np.int64) + window - 1
    return WindowSet(x, y, end, end * 0.12, np.zeros(n, np.int64), ("synthetic",))


def main(argv: list[str] | None = None) -> int:
    p = make_parser("host.bench train", __doc__)
    p.add_argument("--models", nargs="+", default=["lstm"], help="models to time")
    p.add_argument("--iterations", type=int, default=PAPER_ITERATIONS)
    p.add_argument("--batch-size", type=int, default=1024)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--data", help="train on these real windows (session dir or authors' CSV)")
    args = p.parse_args(argv)

    windows = (load_windows(args.data, TrainConfig(window=WINDOW_TICKS, kernel=11))[1]
               if args.data else synthetic_windows())
    split = paper_split(windows, seed=0)[0]
    rows = []
    for name in args.models:
        cfg = TrainConfig(model=name, iterations=args.iterations, batch_size=args.batch_size,
                          threads=args.threads, eval_every=10**9)
        set_determinism(cfg.seed, cfg.threads)
        start = time.perf_counter()
        fold = train_fold(windows, split, cfg)
        wall = time.perf_counter() - start
        per_it = wall / args.iterations
        full = per_it * PAPER_ITERATIONS
        acc = (float(np.mean(fold.bins.label(windows.y_m[split.test])
                             == fold.bins.label(fold.y_pred_m))) if args.data else float("nan"))
        rows.append((name, args.iterations, args.batch_size, args.threads, wall, per_it, full,
                     args.iterations < PAPER_ITERATIONS, acc))

    print(f"train benchmark ({'real windows: ' + args.data if args.data else 'random windows'},"
          f" {len(split.train)} training windows, paper protocol)")
    print(f"{'model':8} {'iters':>6} {'batch':>6} {'thr':>4} {'wall s':>9} {'s/iter':>8} "
          f"{'3000 iters s':>13} {'how':>13} {'target s':>9} {'ok':>4} {'test acc':>9}")
    for name, its, bs, thr, wall, per_it, full, extra, acc in rows:
        how = "extrapolated" if extra else "measured"
        ok = "yes" if full <= TARGET_S else "NO"
        acc_s = f"{acc:.1%}" if acc == acc else "-"
        print(f"{name:8} {its:6d} {bs:6d} {thr:4d} {wall:9.1f} {per_it:8.4f} {full:13.1f} "
              f"{how:>13} {TARGET_S:9d} {ok:>4} {acc_s:>9}")
    return 0
