"""Benchmark: the tracked calibration's time (host.learning.calibration.choose_tracking).

    python -m host.bench calibration                  # 4 folds of 20 000 windows
    python -m host.bench calibration --windows 150000 # the size `make model` fits on

The tracked calibration (host.learning.calibration.choose_tracking; `make model` runs it
on four folds of up to 150 000 windows) chooses the filter's evidence temperature (19
grid values), the output blur (13) and, for the composing walk, its looseness (11) on
the folds' held-out windows. This prints, per motion prior, the time per held-out
window of one filter pass running all 19 grid temperatures at once, of the output NLL
of those 19 posteriors at each of the 13 blurs, and the time of the whole choice over
the folds, which is what the calibration adds to a run. The windows are synthetic:
probabilities a noisy Gaussian around a robot sweeping the room at 10 cm/s, one window
per 50 ms tick.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from functools import partial
from typing import TypeVar

import numpy as np

from host.core.cli import make_parser, positive_int
from host.core.defaults import TICK_S
from host.estimation.tracker import TrackSettings, track_sequence
from host.learning.calibration import (
    LOOSENESS_GRID,
    TEMPERATURE_GRID,
    FoldEvidence,
    choose_tracking,
    output_nll,
)

EDGES = np.linspace(0.17, 4.10, 31)  # the shipped file's 30 bins
PRIORS = {  # the three motion priors training can write (host.estimation.tracker)
    "random-walk": TrackSettings(diffusion_m2ps=0.0049),
    "composing-walk": TrackSettings(walk_m2ps=0.0049),
    "box": TrackSettings(max_speed_mps=0.1),
}


def synthetic_fold(n: int, seed: int) -> FoldEvidence:
    """n held-out windows of a robot sweeping the room, evidence a noisy Gaussian."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * TICK_S
    phase = (t * 0.1) % 6.0
    truth = 0.5 + np.where(phase < 3.0, phase, 6.0 - phase)
    centres = (EDGES[:-1] + EDGES[1:]) / 2
    reading = truth + rng.normal(0, 0.4, n)
    logp = -0.5 * ((centres[None, :] - reading[:, None]) / 0.4) ** 2
    p = np.exp(logp - logp.max(axis=1, keepdims=True))
    return FoldEvidence(p / p.sum(axis=1, keepdims=True), truth, t, np.zeros(n), EDGES)


T = TypeVar("T")


def _nlls(posteriors: np.ndarray, fold: FoldEvidence) -> list[np.ndarray]:
    return [output_nll(x, fold) for x in posteriors]


def _timed(fn: Callable[[], T]) -> tuple[float, T]:
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def main(argv: list[str] | None = None) -> int:
    p = make_parser("host.bench calibration", __doc__)
    p.add_argument("--windows", type=positive_int, default=20_000,
                   help="held-out windows per fold")
    p.add_argument("--folds", type=positive_int, default=4,
                   help="folds (the shipped recipe has 4)")
    p.add_argument("--priors", nargs="+", choices=sorted(PRIORS), default=list(PRIORS),
                   help="motion priors to time")
    args = p.parse_args(argv)
    folds = [[synthetic_fold(args.windows, k)] for k in range(args.folds)]
    one = folds[0][0]
    print(f"calibration benchmark: {args.folds} folds of {args.windows} synthetic held-out "
          f"windows, {len(TEMPERATURE_GRID)} temperatures, one candidate evidence")
    print(f"{'prior':15} {'loosen':>6} {'filter us/win':>14} {'NLL us/win':>11} "
          f"{'choice s':>9} {'chosen T':>9} {'looseness':>10}")
    for name in args.priors:
        motion = replace(PRIORS[name], interval=0.8)
        filter_s, post = _timed(partial(track_sequence, one.probabilities, one.t_s,
                                        one.edges_m, motion, one.segment,
                                        temperatures=TEMPERATURE_GRID))
        nll_s, _ = _timed(partial(_nlls, post, one))
        choice_s, (_, shipped, _) = _timed(partial(choose_tracking, folds,
                                                   [motion] * args.folds, 0.8))
        loosen = len(LOOSENESS_GRID) if motion.motion_prior == "composing-walk" else 1
        print(f"{name:15} {loosen:6d} {1e6 * filter_s / args.windows:14.1f} "
              f"{1e6 * nll_s / args.windows:11.1f} {choice_s:9.1f} "
              f"{shipped.temperature:9.1f} {shipped.looseness:10.2f}")
    return 0
