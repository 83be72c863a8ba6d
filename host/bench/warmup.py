"""Benchmark: is the stated interval honest while the window warms up?

    python -m host.bench warmup --onnx MODEL                  # 8 simulated sessions of 2 min
    python -m host.bench warmup --onnx MODEL --sessions 4 --minutes 1.5

Under a long window (the default recipe's 48 s) host.infer estimates from the first
second of readings, marked degraded ("warming up"), its filter weighing that evidence
less (host.runtime.estimator). This replays fresh simulated sessions (the simulator and
the firmware's SIL, the model's own tick) through the live estimator, as host.infer
--replay does, and prints for the warming-up ticks, by how full the window is, and
for the ticks after it: how many estimates, how often the stated interval held the
simulated camera's distance (its coverage), the interval's mean width and the MAE.
A warm-up coverage well under the stated level means the interval is overconfident
there. The sessions are simulated (a furniture layout the shipped model did not see
by default, day 3): a test of the estimator, not an accuracy figure.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from host.core.cli import make_parser, positive_int
from host.core.limits import SESSION_MAX_S, bounded_float
from host.core.session import read_meta
from host.link.replay import ReplaySource
from host.runtime.estimator import LiveEstimator, TickResult
from host.runtime.onnx_model import DistanceModel, load_model
from host.runtime.output import TruthColumns
from host.runtime.run_source import run_source
from host.runtime.truth import CameraTruth
from host.sim.sil_recording import simulate_recording

WARMING = "warming up"
QUARTERS = 4  # warm-up ticks grouped by how full the window is


@dataclass
class Phase:
    """The truth target's estimates of one phase, over every session."""

    covered: list[bool] = field(default_factory=list)
    width_m: list[float] = field(default_factory=list)
    error_m: list[float] = field(default_factory=list)

    def add(self, lo: float, hi: float, estimate: float, truth: float) -> None:
        self.covered.append(lo <= truth <= hi)
        self.width_m.append(hi - lo)
        self.error_m.append(abs(estimate - truth))

    def row(self, name: str) -> str:
        if not self.covered:
            return f"| {name} | 0 | - | - | - |"
        return (f"| {name} | {len(self.covered)} | {100 * np.mean(self.covered):.1f} | "
                f"{np.mean(self.width_m):.2f} | {100 * np.mean(self.error_m):.1f} |")


@dataclass
class Coverage:
    """Warm-up ticks by quarter of the window held, then the ticks after warm-up."""

    warm: list[Phase]
    after: Phase
    first_estimate_s: list[float]  # per session: first estimate after the first tick


def session_coverage(model: DistanceModel, recording: Path, into: Coverage) -> None:
    """Replay one recording through the live estimator; its estimates into `into`."""
    meta = read_meta(recording)
    truth = CameraTruth.from_session(recording, meta, model.meta.tick_s)
    if truth is None:
        raise ValueError(f"{recording}: no camera truth")
    window_s = model.meta.window * model.meta.tick_s
    start: list[float] = []
    first: list[float] = []

    def on_tick(result: TickResult, columns: TruthColumns) -> None:
        if not start:
            start.append(result.t_s)
        rows = np.flatnonzero(result.target_ids == truth.target_id)
        if not len(rows) or not math.isfinite(columns.truth_m) \
                or result.interval_lo_m is None or result.interval_hi_m is None:
            return  # an untracked run states no interval
        i = int(rows[0])
        lo, hi = float(result.interval_lo_m[i]), float(result.interval_hi_m[i])
        estimate = float(result.distance_m[i])
        if not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(estimate)):
            return
        if not first:
            first.append(result.t_s - start[0])
        if result.reasons.get(i, "").startswith(WARMING):
            held = (result.t_s - start[0]) / window_s
            into.warm[min(QUARTERS - 1, int(held * QUARTERS))].add(lo, hi, estimate,
                                                                   columns.truth_m)
        else:
            into.after.add(lo, hi, estimate, columns.truth_m)

    source = ReplaySource(recording, speed=math.inf)
    source.open()
    try:
        run_source(model, source, LiveEstimator(model, target_ids=list(meta.target_ids)),
                   truth, on_tick)
    finally:
        source.close()
    into.first_estimate_s += first


def sessions(day: int, minutes: float, seed: int, count: int, where: Path) -> Iterator[Path]:
    """`count` fresh simulated recordings (SIL), one seed after another."""
    for k in range(count):
        yield simulate_recording(where / f"s{k}", day=day, minutes=minutes, seed=seed + k)


def report(model: DistanceModel, coverage: Coverage, level: float) -> list[str]:
    """The table: warm-up quarters, then after warm-up."""
    window_s = model.meta.window * model.meta.tick_s
    lines = [f"stated interval: {level:.0%}; window {window_s:g} s; first estimate "
             f"{np.median(coverage.first_estimate_s):.2f} s after the first tick (median "
             f"of {len(coverage.first_estimate_s)} sessions)", "",
             "| phase | estimates | coverage % | mean width m | MAE cm |", "|---|---|---|---|---|"]
    for q, phase in enumerate(coverage.warm):
        lines.append(phase.row(f"warming up, window {100 * q // QUARTERS}-"
                               f"{100 * (q + 1) // QUARTERS} % held"))
    pooled = Phase([c for p in coverage.warm for c in p.covered],
                   [w for p in coverage.warm for w in p.width_m],
                   [e for p in coverage.warm for e in p.error_m])
    lines.append(pooled.row("warming up, all"))
    lines.append(coverage.after.row("after warm-up"))
    return lines


TOOL = "host.bench warmup"


def main(argv: list[str] | None = None) -> int:
    p = make_parser(TOOL, __doc__)
    p.add_argument("--onnx", type=Path, default=Path("models/lstm.onnx"),
                   help="exported model; a long window shows the warm-up (the default "
                        "recipe's 48 s; the shipped file's 1 s window has none)")
    p.add_argument("--sessions", type=positive_int, default=8, help="simulated sessions")
    p.add_argument("--minutes", type=bounded_float(0.0, SESSION_MAX_S / 60, " min",
                                                   low_ok=False), default=2.0,
                   help="length of each session")
    p.add_argument("--day", type=int, default=3, help="furniture layout (day) 0-15")
    p.add_argument("--seed", type=int, default=100, help="first session's seed")
    args = p.parse_args(argv)
    model = load_model(args.onnx, threads=1)
    coverage = Coverage([Phase() for _ in range(QUARTERS)], Phase(), [])
    level = float(model.meta.tracking.get("interval", 0.8))
    with tempfile.TemporaryDirectory(prefix="warmup-") as scratch:
        for recording in tqdm(sessions(args.day, args.minutes, args.seed, args.sessions,
                                       Path(scratch)), total=args.sessions, desc="sessions"):
            session_coverage(model, recording, coverage)
    print("\n".join(report(model, coverage, level)))
    if not any(p.covered for p in coverage.warm):
        print(f"(no warm-up phase: {args.onnx}'s window is full when estimates start)")
    return 0
