"""Train a distance model under a named protocol and write a run directory.

    python -m host.train --data DIR --model lstm --protocol paper --out runs/lstm
    python -m host.train --data DIR --out runs/default     # the default recipe
    python -m host.train --data DIR --model lstm --quick   # a first try: minutes
    python -m host.train --data DIR --model lstm --protocol paper --patience 0  # the authors'

With no --model, the default recipe is trained (host.learning.config.default_config; see
docs/evaluation.md): ContextRidge on running means over 0.12 to 48 s, every link
relative to the references' level over the first 60 s, the forward filter on top,
its temperatures fitted on the protocol's held-out folds and stored with the model,
and the shipped model refitted on every window (--refit is implied). The paper's
models stay available by name.

`--data` is a session directory, a directory of sessions, or one of the authors'
CSV files (imported on the fly). The run directory holds:

    weights.safetensors  the network's tensors (safetensors: no code, nothing unpickled)
    checkpoint.json  model_name, model_kwargs, norm_mean, norm_std (per input column,
                    dBm), bin_edges (metres), window, node_ids (input column order,
                    target first), node_roles, tick_s, data_fingerprint, protocol, metrics
    config.json     the full training configuration
    metrics.json    the protocol's metrics (overall, per session, per fold), curves
    *.png           accuracy and E over iterations, error CDF, predicted vs true distance

Under `blocked` and `loso` every fold trains its own model (normalisation and bins
refitted on the fold's training part); metrics pool the folds' test predictions and
the checkpoint holds the last fold's model, or with `--refit` one more model trained
the same way on every window (the metrics then describe the recipe, measured on
data each fold's model never saw).

A network stops early: every --check-every iterations its --stop-metric (by default
the bin error) on a held-out share of the fold's training windows (--held-out-share;
the latest part of each session, or of each of --held-out-pieces stretches of it,
under `paper` a random share) is measured, and after --patience checks without a new
best the fold stops with its best weights; --iterations is a ceiling, and each fold's
stopping iteration is printed and kept in metrics.json. --patience 0 runs every
iteration (the authors' fixed 3 000 under `paper`). Before the first fold it says how
long an iteration takes here and what the run costs at most at that pace.

It prints which sessions it loaded and which it skipped (and why: too short, no
camera distance, no complete window), and refuses sessions with different tick
intervals unless `--mix-tick-intervals`. Ctrl-C stops after the iteration in hand
and saves the folds done and the fold in progress to `OUT/resume.pt` (exit 130);
the same command with `--resume` continues it and ends with the weights an
uninterrupted run would have had; `--force` discards it and starts afresh. A second
Ctrl-C stops at once, saving nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from host.core.cli import (
    EXIT_INTERRUPTED,
    make_parser,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    run_tool,
)
from host.core.defaults import WINDOW_TICKS
from host.core.errors import InputError, one_line
from host.estimation.motion_prior import MOTION_PRIORS
from host.learning.checkpoint import CONFIG_FILE
from host.learning.config import (
    DEFAULT_RECIPE,
    LR_SCHEDULES,
    MODEL_WINDOWS,
    TrainConfig,
    default_config,
)
from host.learning.dataset import SessionSeries, WindowSet
from host.learning.early_stopping import STOP_METRICS
from host.learning.heading import USE_HEADING
from host.learning.models import MODELS, build_model
from host.learning.preparation import load_series, uses_heading
from host.learning.recipe import train_recipe
from host.learning.splits import PROTOCOLS
from host.learning.training import TrainingInterrupted

TOOL = "host.train"
TICK_TOLERANCE = 0.05  # relative: tick intervals closer than this are the same kind
RESUME_FILE = "resume.pt"  # the state Ctrl-C saves (read back with weights_only=True)


# --quick: what a first try needs to see the pipeline through (host.train --help)
QUICK = {"n_folds": 2, "iterations": 300, "check_every": 25}


def _share(text: str) -> float:
    value = non_negative_float(text)
    if value >= 1:
        raise argparse.ArgumentTypeError(f"must be below 1, got {text}")
    return value


def _parse_kwargs(items: list[str]) -> dict[str, Any]:
    """--set key=value pairs; values parsed as JSON where possible (numbers, lists)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise InputError(f"--set expects key=value, got {item!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def build_parser() -> argparse.ArgumentParser:
    d = TrainConfig()
    p = make_parser(TOOL, __doc__)
    p.add_argument("--data", required=True,
                   help="session dir, dir of sessions, or an authors' CSV file")
    p.add_argument("--model", default=DEFAULT_RECIPE, choices=[DEFAULT_RECIPE, *sorted(MODELS)],
                   help="a model, or the default recipe (see above)")
    p.add_argument("--protocol", default=d.protocol, choices=PROTOCOLS,
                   help="paper: a random 80/20 split of windows; blocked: contiguous folds "
                        "in time; loso: one session (or group) held out per fold")
    p.add_argument("--iterations", type=positive_int, default=d.iterations,
                   help="gradient steps per fold at most (early stopping usually ends "
                        "sooner; --patience 0 runs them all)")
    p.add_argument("--batch-size", type=positive_int, default=d.batch_size,
                   help="windows per gradient step")
    p.add_argument("--lr", type=positive_float, default=d.lr, help="Adam's learning rate")
    p.add_argument("--lr-schedule", default=d.lr_schedule, choices=LR_SCHEDULES,
                   help="constant (the paper's) or cosine decay to 0 over the iterations")
    p.add_argument("--clip-norm", type=positive_float, default=d.clip_norm,
                   help="gradients clipped to this norm")
    p.add_argument("--weight-decay", type=non_negative_float, default=d.weight_decay,
                   help="Adam's L2 penalty")
    p.add_argument("--seed", type=non_negative_int, default=d.seed,
                   help="for the splits, the initial weights and the batches")
    p.add_argument("--window", type=positive_int, default=None,
                   help=f"ticks per window W (default {d.window}; ctxridge: "
                        f"{MODEL_WINDOWS['ctxridge']})")
    p.add_argument("--kernel", type=positive_int, default=d.kernel,
                   help="median kernel on distance")
    p.add_argument("--bins", type=positive_int, default=d.n_bins,
                   help="distance classes over the training range")
    p.add_argument("--folds", type=positive_int, default=d.n_folds, help="blocked: number of folds")
    p.add_argument("--adapt-s", type=non_negative_float, default=d.adapt_s,
                   help="loso: seconds of the held-out session used for adaptation")
    p.add_argument("--loso-groups", type=non_negative_int, default=d.loso_groups, metavar="G",
                   help="loso: deal the sessions (name order) into G folds, session i into "
                        "fold i mod G (0: one session per fold)")
    p.add_argument("--track", action="store_true",
                   help="score the forward filter's estimate and fit its interval's "
                        "calibration too (stored with the model; the default recipe "
                        "always does)")
    p.add_argument("--running-centre", action="store_true",
                   help="read every link relative to its own running mean since the session "
                        "started (what sets a link's level for a whole session is removed; "
                        "the shipped LSTM does; in the default recipe, in place of the "
                        "references' level)")
    p.add_argument("--hold-rows", type=non_negative_float, nargs="+", default=[],
                   metavar="S", help="hold training session k at row interval S[k mod n] "
                   "seconds (0: as recorded), as a slower coordinator or log would give it")
    p.add_argument("--zero-references", action="store_true",
                   help="the reference columns enter the network as 0 (it reads the target "
                        "link only; the references still gate which estimates are trusted)")
    p.add_argument("--motion-prior", choices=MOTION_PRIORS, default=d.motion_prior,
                   help="the tracker's motion prior: a random walk of the training tracks' "
                        "diffusion over 10 s (smeared by the bin at each step), the same "
                        "walk composing across steps and loosened on held-out folds, or "
                        "a box of their top speed over 1 s")
    p.add_argument("--heading", choices=USE_HEADING, default=d.use_heading,
                   help="correct the target for the robot's heading (camera.csv "
                        "heading_deg): auto = when every session has one; training "
                        "sessions with their camera labels, held-out ones label-free")
    p.add_argument("--heading-law", choices=("on", "off"),
                   default="on" if d.heading_law else "off",
                   help="with the heading used and the filter on: a held-out session's "
                        "filter also weighs the path-loss law of its corrected reading, as "
                        "host.infer does with a heading source (off: the network alone)")
    p.add_argument("--refit", action="store_true",
                   help="after the folds, train the checkpoint's model on every window")
    p.add_argument("--eval-every", type=positive_int, default=d.eval_every,
                   help="iterations between test evaluations (for the curves)")
    p.add_argument("--patience", type=non_negative_int, default=d.patience,
                   help="early stopping: checks of the held-out --stop-metric without a new best "
                        "before a fold stops (its best weights kept); 0: run every "
                        "iteration (the authors' fixed count, e.g. --protocol paper "
                        "--patience 0)")
    p.add_argument("--held-out-share", type=_share, default=d.held_out_share,
                   help="early stopping: share of each fold's training windows held out "
                        "for the check (the latest of each session; under paper a random "
                        "share)")
    p.add_argument("--held-out-pieces", type=positive_int, default=d.held_out_pieces,
                   help="early stopping: equal stretches of each session in time whose "
                        "latest share is held out (1: the session's end alone; not "
                        "under paper)")
    p.add_argument("--stop-metric", choices=STOP_METRICS, default=d.stop_metric,
                   help="early stopping: what the check measures on the held-out windows "
                        "(loss: the cross-entropy; bin-error: the mean distance in bins "
                        "from the arg-max bin to the true one)")
    p.add_argument("--check-every", type=positive_int, default=d.check_every,
                   help="early stopping: iterations between checks")
    p.add_argument("--quick", action="store_true",
                   help=f"a quick try: {QUICK['n_folds']} folds, at most "
                        f"{QUICK['iterations']} iterations each, checked every "
                        f"{QUICK['check_every']} (minutes, not hours; the figures are a "
                        "try's, not a measurement)")
    p.add_argument("--force", action="store_true",
                   help=f"start afresh in an --out that holds an interrupted run (its "
                        f"{RESUME_FILE} is deleted)")
    p.add_argument("--threads", type=positive_int, default=d.threads,
                   help="torch threads for training")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="model keyword argument, e.g. --set cells=[32,64] (repeatable)")
    p.add_argument("--out", type=Path, default=Path("runs/latest"), help="run directory")
    p.add_argument("--no-plots", action="store_true", help="write no *.png into the run "
                   "directory")
    p.add_argument("--mix-tick-intervals", action="store_true",
                   help="train on sessions whose tick intervals differ (refused otherwise: a "
                        "window of W ticks then spans different lengths of time)")
    p.add_argument("--resume", action="store_true",
                   help=f"continue the run in --out that Ctrl-C stopped (its {RESUME_FILE})")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_tool(TOOL, lambda: _train(args))


def _reserved_kwargs(kwargs: dict[str, Any]) -> None:
    for key, option in (("window", "--window"), ("n_nodes", "the data"), ("n_bins", "--bins")):
        if key in kwargs:
            raise InputError(f"--set {key}=... is not a model option here: it comes from "
                             f"{option}")


def report_sessions(series: list[SessionSeries], windows: WindowSet | None, window: int,
                    mix_ok: bool, law: bool = False) -> None:
    """Say which sessions were loaded and which gave no window (and why); refuse to mix
    tick intervals unless asked. `windows` None: none gave any; `law`: held-out sessions
    with a heading weigh the path-loss law (a tracked recipe with heading_law)."""
    counts = (np.bincount(windows.session, minlength=len(series)) if windows is not None
              else np.zeros(len(series), dtype=np.int64))
    for k, s in enumerate(series):
        if counts[k]:
            print(f"{TOOL}: loaded {s.name}: {len(s.t_s)} ticks of {s.tick_s:g} s, "
                  f"{counts[k]} windows", file=sys.stderr)
            continue
        if len(s.t_s) < window:
            why = f"{len(s.t_s)} ticks, fewer than one window of {window}"
        elif not np.isfinite(s.distance_m).any():
            why = "no camera distance on any tick"
        else:
            why = "no window with every node heard and a camera distance"
        print(f"{TOOL}: skipped {s.name}: {why}", file=sys.stderr)
    if windows is not None:
        print(heading_line(series, windows.heading_corrected, law), file=sys.stderr)
    intervals = sorted({round(s.tick_s, 6) for k, s in enumerate(series) if counts[k]})
    # Intervals within TICK_TOLERANCE of each other are one kind (the authors' 0.12 s
    # recordings measure 0.120 and 0.122 s); further apart, a window means another span.
    if intervals and intervals[-1] > intervals[0] * (1 + TICK_TOLERANCE) and not mix_ok:
        raise InputError("the sessions have different tick intervals ("
                         + ", ".join(f"{t:g} s" for t in intervals)
                         + "): pass --mix-tick-intervals to train on them together, or give "
                         "--data one kind")


def heading_line(series: list[SessionSeries], used: bool, law: bool = False) -> str:
    """Whether the target is corrected for the robot's heading, and why."""
    have = sum(s.heading_deg is not None for s in series)
    if used:
        weighed = ", their filter weighing the path-loss law of that reading" if law else ""
        return (f"{TOOL}: heading used: each session's target corrected for its antenna "
                f"pattern (training sessions with their camera labels, held-out ones "
                f"label-free{weighed}); {have} of {len(series)} sessions have a camera "
                "heading")
    return (f"{TOOL}: heading not used ({have} of {len(series)} sessions have a camera "
            "heading)")


def _train(args: argparse.Namespace) -> int:
    if args.model == DEFAULT_RECIPE:
        return _train_default(args)
    cfg = TrainConfig(model=args.model, model_kwargs=_parse_kwargs(args.set),
                      protocol=args.protocol, iterations=args.iterations,
                      batch_size=args.batch_size, lr=args.lr,
                      lr_schedule=args.lr_schedule, clip_norm=args.clip_norm,
                      weight_decay=args.weight_decay, seed=args.seed,
                      window=args.window or MODEL_WINDOWS.get(args.model, WINDOW_TICKS),
                      kernel=args.kernel, n_bins=args.bins, n_folds=args.folds,
                      adapt_s=args.adapt_s, loso_groups=args.loso_groups,
                      refit=args.refit, eval_every=args.eval_every, track=args.track,
                      threads=args.threads, running_centre=args.running_centre,
                      hold_row_intervals_s=list(args.hold_rows),
                      zero_references=args.zero_references, motion_prior=args.motion_prior,
                      patience=args.patience, held_out_share=args.held_out_share,
                      held_out_pieces=args.held_out_pieces, stop_metric=args.stop_metric,
                      check_every=args.check_every, use_heading=args.heading,
                      heading_law=args.heading_law == "on")
    if args.quick:
        cfg = replace(cfg, n_folds=QUICK["n_folds"],
                      iterations=min(cfg.iterations, QUICK["iterations"]),
                      check_every=min(cfg.check_every, QUICK["check_every"]))
    _reserved_kwargs(cfg.model_kwargs)
    build_model(cfg.model, **cfg.model_kwargs)  # an unknown or bad --set fails here, not later
    return _run(args, cfg)


# Options of gradient training: the default recipe is fitted in closed form, so they
# would change nothing it computes.
GRADIENT_ONLY = ("iterations", "batch_size", "lr", "lr_schedule", "clip_norm",
                 "weight_decay", "eval_every", "patience", "held_out_share",
                 "held_out_pieces", "stop_metric", "check_every")


def _refuse_what_the_recipe_does_not_take(args: argparse.Namespace) -> None:
    """A one-line error, before any work, for an option the default recipe would
    silently ignore: a model's arguments, a window, gradient training's options."""
    if args.set:
        raise InputError("--set sets a model's arguments: give --model MODEL with it (the "
                         "default recipe has its own)")
    if args.window:
        raise InputError("--window does not apply to the default recipe (its window is "
                         "48 s of the data's ticks)")
    parser = build_parser()
    given = [f"--{name.replace('_', '-')}" for name in GRADIENT_ONLY
             if getattr(args, name) != parser.get_default(name)]
    if given:
        raise InputError(f"{', '.join(given)}: gradient training's option(s); the default "
                         "recipe is fitted in closed form (give --model lstm, cnn or fcn "
                         "with them)")


def _train_default(args: argparse.Namespace) -> int:
    """The default recipe: its contexts follow the data's tick, so read the data first."""
    _refuse_what_the_recipe_does_not_take(args)
    series = load_series(args.data, TrainConfig(kernel=args.kernel, use_heading=args.heading))
    tick = float(np.median([s.tick_s for s in series]))
    heading = uses_heading(series, TrainConfig(use_heading=args.heading))
    cfg = default_config(tick, heading, protocol=args.protocol, seed=args.seed, kernel=args.kernel,
                         n_bins=args.bins, n_folds=args.folds, adapt_s=args.adapt_s,
                         loso_groups=args.loso_groups, refit=True, threads=args.threads,
                         motion_prior=args.motion_prior, use_heading=args.heading,
                         heading_law=args.heading_law == "on",
                         running_centre=args.running_centre,
                         zero_references=args.zero_references,
                         hold_row_intervals_s=list(args.hold_rows))
    if args.quick:
        cfg = replace(cfg, n_folds=QUICK["n_folds"])
    return _run(args, cfg, series)


def _run(args: argparse.Namespace, cfg: TrainConfig,
         series: list[SessionSeries] | None = None) -> int:
    cfg.validate()
    if args.resume and args.force:
        raise InputError("--resume continues the interrupted run, --force discards it: "
                         "give one of them")
    resume = _read_resume(args.out, cfg) if args.resume else None
    if not args.resume and (args.out / RESUME_FILE).is_file():
        if not args.force:
            raise InputError("holds an interrupted run: pass --resume to continue it, "
                             "--force to start afresh, or another --out", args.out)
        (args.out / RESUME_FILE).unlink()

    def report(series: list[SessionSeries], windows: WindowSet | None) -> None:
        report_sessions(series, windows, cfg.window, args.mix_tick_intervals or windows is None,
                        law=cfg.track and cfg.heading_law)

    try:
        run = train_recipe(args.data, cfg, args.out, plots=not args.no_plots, report=report,
                           resume=resume, catch_interrupt=True, series=series)
    except TrainingInterrupted as exc:
        return _save_interrupted(args.out, cfg, exc)
    metrics = run.metrics
    (args.out / RESUME_FILE).unlink(missing_ok=True)
    print(summary_line(cfg.name, cfg.protocol, metrics["overall"], metrics["constant"])
          + f"  -> {args.out}")
    return 0


def _save_interrupted(out: Path, cfg: TrainConfig, exc: TrainingInterrupted) -> int:
    """Ctrl-C: the folds so far and the fold in hand, saved to continue with --resume."""
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / (RESUME_FILE + ".tmp")
    torch.save({"config": asdict(cfg), **exc.resume_state()}, tmp)
    os.replace(tmp, out / RESUME_FILE)
    (out / CONFIG_FILE).write_text(json.dumps(asdict(cfg), indent=2) + "\n")
    where = (f"fold {len(exc.folds)} at iteration {exc.state['iteration']}"
             if exc.state else f"after {len(exc.folds)} fold(s)")
    print(f"{TOOL}: interrupted {where}; saved to {out / RESUME_FILE}: run the same "
          "command with --resume to continue", file=sys.stderr)
    return EXIT_INTERRUPTED


def _read_resume(out: Path, cfg: TrainConfig) -> dict[str, Any]:
    path = out / RESUME_FILE
    if not path.is_file():
        raise InputError(f"no interrupted run to resume (no {RESUME_FILE})", out)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)  # plain types only
    except Exception as exc:  # noqa: BLE001 - unpickling junk raises many kinds
        raise InputError(f"not a resumable state ({one_line(exc, 120)})", path) from None
    if not isinstance(state, dict) or state.get("config") != asdict(cfg):
        saved = state.get("config", {}) if isinstance(state, dict) else {}
        changed = sorted(k for k, v in asdict(cfg).items() if saved.get(k) != v)
        raise InputError("was saved with other settings (" + ", ".join(changed)
                         + "): resume with the command that started it", path)
    return state


def summary_line(model: str, protocol: str, scores: dict[str, Any],
                 constant: dict[str, Any]) -> str:
    """One line: every figure of the model beside the constant's on the same windows."""
    def pair(key: str, fmt: str) -> str:
        return (f"{format(scores[key]['value'], fmt)} (constant "
                f"{format(constant[key]['value'], fmt)})")
    line = (f"{model} [{protocol}] bin accuracy {pair('bin_accuracy', '.1%')}  "
            f"E (the paper's error bound) {pair('e_cm', '.2f')} cm  "
            f"MAE {pair('mae_cm', '.1f')} cm")
    cov, ece = scores.get("interval_coverage"), scores.get("ece")
    if cov:
        line += f"  {scores['interval']:.0%} interval covers {cov['value']:.1%}"
    if ece:  # absent where a window's confidence is not finite, though coverage is stated
        line += f"  ECE {ece['value']:.3f}"
    return line


if __name__ == "__main__":
    sys.exit(main())
