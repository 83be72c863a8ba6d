"""Where early stopping's held-out share should come from: each session's end alone
(`held_out_pieces` 1) or the latest share of several equal stretches of it (5), beside
every iteration run (patience 0), for the paper's LSTM under `blocked`, on simulated
sessions only (tuning seeds from host.evaluate.heading.TUNING_SEED_BASE, never the
shared recordings).

One of the sessions is two recordings of different layouts and mounts appended, as
logs often are (the authors' pos1 is two recordings appended): the case a session's end
stands for badly.

    PYTHONPATH=. python docs/scripts/held_out_pieces_study.py [MINUTES] [ITERATIONS] [RUN...]

RUN names the rows to run (default: end, pieces, every): end and pieces stop on the
held-out cross-entropy; end-bins and pieces-bins on the held-out bin error instead.
"""
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from host.evaluate.heading import TUNING_SEED_BASE
from host.learning.config import TrainConfig
from host.learning.dataset import WindowSet
from host.learning.preparation import load_windows
from host.learning.protocol import fold_errors, run_protocol
from host.learning.training import set_determinism
from host.sim.generate import simulate
from host.sim.scenario import load_scenario
from host.sim.session_files import write_sim_session

DAYS = (4, 5, 6, 7)  # layouts the shipped model's training uses too: no evaluation day


def appended(windows: WindowSet, first: int, second: int) -> WindowSet:
    """`second`'s windows as a later part of session `first` (its ticks after first's)."""
    session, end_tick = windows.session.copy(), windows.end_tick.copy()
    later = session == second
    end_tick[later] += int(end_tick[session == first].max()) + windows.window + 1
    session[later] = first
    names = list(windows.names)
    names[first] = f"{names[first]}+{names[second]}"
    keep = [k for k in range(len(names)) if k != second]
    remap = np.full(len(names), -1)
    remap[keep] = np.arange(len(keep))
    return replace(windows, session=remap[session], end_tick=end_tick,
                   names=tuple(names[k] for k in keep))


def main() -> None:
    minutes = float(sys.argv[1]) if len(sys.argv) > 1 else 12.0
    iterations = int(sys.argv[2]) if len(sys.argv) > 2 else 1500
    scenario = load_scenario(None)
    with tempfile.TemporaryDirectory() as tmp:
        for k, day in enumerate(DAYS):
            write_sim_session(simulate(scenario, day, minutes, TUNING_SEED_BASE + k,
                                       name=f"day{day}"), Path(tmp) / f"s{k}")
        base = TrainConfig(model="lstm", iterations=iterations, threads=1, eval_every=iterations,
                           stop_metric="loss")  # the rows' metric is named in each run
        _, windows = load_windows(tmp, base)
    windows = appended(windows, 0, 1)
    runs = {"end": ("end alone (pieces 1)", replace(base, held_out_pieces=1)),
            "pieces": ("5 stretches (pieces 5)", replace(base, held_out_pieces=5)),
            "end-bins": ("end alone, bin error", replace(base, stop_metric="bin-error")),
            "pieces-bins": ("5 stretches, bin error",
                            replace(base, held_out_pieces=5, stop_metric="bin-error")),
            "every": ("every iteration (patience 0)", replace(base, patience=0))}
    chosen = sys.argv[3:] or ["end", "pieces", "every"]
    print(f"{len(windows)} windows, sessions {', '.join(windows.names)}; blocked, "
          f"{iterations} iterations at most\n")
    print("| held-out | stopping iterations | MAE cm per session (x constant) | pooled | s |")
    print("|---|---|---|---|---|")
    for label, cfg in (runs[name] for name in chosen):
        set_determinism(cfg.seed, cfg.threads)
        started = time.monotonic()
        result = run_protocol(windows, cfg, progress=False, jobs=2)
        errors, session = fold_errors(result)
        constant, _ = fold_errors(result, constant=True)
        per = [f"{errors.abs_cm[session == s].mean():.1f} "
               f"({errors.abs_cm[session == s].mean() / constant.abs_cm[session == s].mean():.2f})"
               for s in np.unique(session)]
        stops = [f.stopped_iteration if f.stopped_iteration is not None else iterations
                 for f in result.folds]
        print(f"| {label} | {stops} | {' / '.join(per)} | {errors.abs_cm.mean():.1f} "
              f"({errors.abs_cm.mean() / constant.abs_cm.mean():.2f}) "
              f"| {time.monotonic() - started:.0f} |", flush=True)


if __name__ == "__main__":
    main()
