"""`python -m host.bench sim`: time to generate and write simulated sessions on one core.

Target (issue 5): a 60-minute session at 20 Hz in at most 10 s on one core,
counting everything `python -m host.sim session` does (simulate + write files).
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

from host.core.cli import make_parser

TARGET_S = 10.0


def _pin_to_one_core() -> str:
    """Restrict this process to one CPU so the figure is a one-core figure."""
    if hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    return "not pinned (no sched_setaffinity on this OS)"


def main(argv: list[str]) -> int:
    p = make_parser("host.bench sim", __doc__)
    p.add_argument("--minutes", type=float, nargs="+", default=[10.0, 60.0])
    p.add_argument("--repeats", type=int, default=3, help="runs per size; the median is shown")
    args = p.parse_args(argv)
    pinned = _pin_to_one_core()
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")

    # Imported after pinning, so any thread pool numpy starts sees one core.
    from host.sim.generate import simulate
    from host.sim.scenario import load_scenario
    from host.sim.session_files import write_sim_session

    scenario = load_scenario()
    print(f"host.sim session generation, default scenario, day 0 ({pinned})")
    print(f"{'minutes':>8} {'ticks':>8} {'simulate_s':>11} {'write_s':>8} {'total_s':>8} "
          f"{'target':>8} {'result':>6}")
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for minutes in args.minutes:
            sims, writes = [], []
            for k in range(args.repeats):
                t0 = time.perf_counter()
                result = simulate(scenario, 0, minutes, seed=k)
                t1 = time.perf_counter()
                write_sim_session(result, Path(tmp) / f"m{minutes:g}_{k}")
                t2 = time.perf_counter()
                sims.append(t1 - t0)
                writes.append(t2 - t1)
            sim_s, write_s = statistics.median(sims), statistics.median(writes)
            total = sim_s + write_s
            limit = TARGET_S * minutes / 60.0
            passed = total <= limit
            ok &= passed
            print(f"{minutes:>8g} {len(result.ticks):>8} {sim_s:>11.2f} {write_s:>8.2f} "
                  f"{total:>8.2f} {'<=' + format(limit, '.1f'):>8} "
                  f"{'ok' if passed else 'SLOW':>6}")
    return 0 if ok else 1
