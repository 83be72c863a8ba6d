"""The shipped model's pipeline (`make model`, `python -m host.release`): library calls only.

Everything comes from what the repository can produce itself, as the recipe
(models/recipes/shipped.json, host.release.recipe) says:
1. the simulated training sessions (host.sim, in this process): for the shipped model
   eleven furniture layouts (days 0-2, the testbed's, and 4-11, extra layouts of the
   same room), four sessions each with their own seeds, so the network sees many
   layouts and, per layout, several session-level radio drifts instead of learning one
   session's RSSI levels;
2. training under the recipe's TrainConfig (host.learning.recipe.train_recipe: run_protocol, then
   host.learning.checkpoint.save_run), its folds' fits and calibration filters `jobs` at
   a time in worker processes (host.learning.forked, the same bits): for the shipped
   model `loso` with four groups,
   each fold holding out one session of every layout, so the pooled test folds are the
   honest "new session in a known room" figure, then the same recipe refitted on every
   session is the model shipped;
3. export with its parity check (export.export), which stores the constant-mean
   baseline the run scored on exactly the same folds;
4. the held-out layouts the model never saw, each recorded through the firmware SIL and
   replayed through the runtime (host.runtime.run_source.replay_recording), scored
   against the camera next to the constant baseline: what a user gets when the
   furniture moves;
5. the bundled demo recording (host/data/demo, `make demo-data`), scored the same way,
   with the spread of the predicted bins (a model collapsed onto one or two bins shows
   here).

The figures land in WORK/card.json, which models/README.md quotes.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from export.__main__ import export
from host.core.errors import WifiDistanceError
from host.learning.recipe import train_recipe
from host.release.parallel import available_cores, run_jobs
from host.release.recipe import Recipe, SimSession
from host.release.stages import StageClock
from host.runtime.onnx_model import DistanceModel, load_model
from host.runtime.run_source import replay_recording
from host.sim.sil_recording import DEMO_RECORDING, simulate_recording, simulate_session


class ReleaseError(WifiDistanceError, RuntimeError):
    """A step of the release pipeline cannot go on (one-line message)."""


def simulate_sessions(data: Path, sessions: list[SimSession], jobs: int = 1) -> list[Path]:
    """The training sessions, written under `data` (which is emptied first: sessions of
    an older recipe would join training), `jobs` at a time."""
    if data.exists():
        shutil.rmtree(data)
    run_jobs(_simulate, [(data / s.name, s.day, s.minutes, s.seed) for s in sessions], jobs)
    return [data / s.name for s in sessions]


def _simulate(out: Path, day: int, minutes: float, seed: int) -> None:
    simulate_session(out, day, minutes, seed)  # its files, not its arrays, come back


def train_run(data: Path, recipe: Recipe, run: Path, progress: bool = True,
              clock: StageClock | None = None, jobs: int = 1) -> dict[str, Any]:
    """Train the recipe's configuration on `data` into run directory `run`, its folds
    `jobs` at a time (the same bits as one after the other); its metrics (the folds'
    and the calibration's wall times into `clock`)."""
    # No figures: the release's run directory is what export reads, and a trace of its
    # 44 sessions is a 1 100 x 14 500 pixel image (31 s of the profiled training stage).
    trained = train_recipe(data, recipe.train, run, progress=progress, plots=False,
                           jobs=jobs)
    if clock is not None:
        clock.stages.update(trained.result.timings)
    return trained.metrics


def bin_spread(bins: np.ndarray, n_classes: int) -> dict[str, Any]:
    """How many bins the model uses: a collapsed model puts nearly everything in one or two."""
    counts = np.bincount(bins, minlength=n_classes)
    share = np.sort(counts)[::-1] / max(1, len(bins))
    return {"distinct_bins": int((counts > 0).sum()), "top_bin_share": float(share[0]),
            "top2_share": float(share[:2].sum()),
            "bins_with_1pct": int((counts >= 0.01 * len(bins)).sum())}


def score_replay(model: DistanceModel, recording: Path) -> dict[str, Any]:
    """Replay a recording through the runtime as fast as it goes and score it against its
    camera: the model beside the constant prediction stored in it, over the same ticks."""
    constant = model.meta.constant_prediction_m
    if constant is None:
        raise ReleaseError(f"{model.path}: no constant_prediction_m in its metadata")
    run = replay_recording(model, recording)
    if run.scored is None or not len(run.scored):
        raise ReleaseError(f"{recording}: no estimate with a camera truth to score")
    est, truth, bins = run.scored.arrays()
    return {"n": len(run.scored), "lstm_mae_cm": float(np.mean(np.abs(est - truth)) * 100),
            "lstm_median_cm": float(np.median(np.abs(est - truth)) * 100),
            "constant_m": constant,
            "constant_mae_cm": float(np.mean(np.abs(constant - truth)) * 100),
            "bin_spread": bin_spread(bins, model.meta.n_classes),
            "truth": "camera.csv distance (unfiltered), through SIL raw.bin and the runtime "
                     "(host.runtime.run_source.replay_recording)"}


def held_out(model: DistanceModel, work: Path, sessions: list[SimSession],
             jobs: int = 1) -> dict[str, Any]:
    """Unseen layouts through the SIL and the runtime: the "furniture moved" figures,
    `jobs` layouts at a time."""
    scores = run_jobs(_held_out_day, [(model.path, work / s.name, s) for s in sessions], jobs,
                      time_shared=True)  # equal lengths: all at once, not in rounds
    days = {str(s.day): score for s, score in zip(sessions, scores, strict=True)}
    n = sum(d["n"] for d in days.values())
    pooled = {key: sum(d[key] * d["n"] for d in days.values()) / n
              for key in ("lstm_mae_cm", "constant_mae_cm")}
    return {"days": [s.day for s in sessions], "minutes": sessions[0].minutes,
            "seeds": {str(s.day): s.seed for s in sessions}, "n": n, **pooled,
            "per_day": days}


def _held_out_day(model_path: Path, out: Path, s: SimSession) -> dict[str, Any]:
    """One unseen layout recorded through the SIL and scored (a worker's job)."""
    rec = simulate_recording(out, day=s.day, minutes=s.minutes, seed=s.seed)
    return score_replay(load_model(model_path), rec)


def build(recipe: Recipe, out: Path, work: Path, minutes_per_day: float | None = None,
          heldout_minutes: float | None = None, demo: Path = DEMO_RECORDING,
          progress: bool = True, jobs: int | None = None) -> dict[str, Any]:
    """Run every step, the independent ones `jobs` at a time (default: one per core);
    returns the model card (also written to work/card.json), with each stage's wall time
    under "timings"."""
    jobs = available_cores() if jobs is None else jobs
    clock = StageClock()
    data = work / "data"
    sessions = recipe.train_sessions.sessions(minutes_per_day)
    with clock("simulate_s"):
        simulate_sessions(data, sessions, jobs)
    run = work / "run"
    with clock("train_s"):
        train_run(data, recipe, run, progress, clock, jobs)
    with clock("export_s"):
        parity = export(run, out, data)
    model = load_model(out)
    metrics = model.meta.metrics  # the run's metrics + its constant baseline
    card = {
        "recipe": recipe.as_dict(),
        "train_days": list(recipe.train_sessions.days),
        "minutes_per_day": sessions[0].minutes * recipe.train_sessions.sessions_per_day,
        "sessions_per_day": recipe.train_sessions.sessions_per_day,
        "parity": parity,
        # keyed by the protocol the folds used ("loso" for the shipped recipe)
        recipe.train.protocol: {
            "lstm": {k: v for k, v in metrics.items() if k != "constant_baseline"},
            "constant": metrics["constant_baseline"]},
        "constant_prediction_m": model.meta.constant_prediction_m,
    }
    with clock("held_out_s"):
        card["held_out"] = held_out(model, work, recipe.held_out.sessions(heldout_minutes),
                                    jobs)
    with clock("demo_s"):
        card["demo"] = score_replay(model, demo)
    card["timings"] = {**clock.stages, "total_s": clock.total(), "jobs": jobs}
    (work / "card.json").write_text(json.dumps(card, indent=2) + "\n")
    return card
