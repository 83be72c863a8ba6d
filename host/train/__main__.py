"""Train a distance model under a named protocol and write a run directory.

    python -m host.train --data DIR --model lstm --protocol paper --out runs/lstm
    python -m host.train --data DIR --out runs/default     # the default recipe

With no --model, the default recipe is trained (training.default_config; see
docs/evaluation.md): ContextRidge on running means over 0.12 to 48 s, every link
relative to the references' level over the first 60 s, the forward filter on top,
its temperatures fitted on the protocol's held-out folds and stored with the model,
and the shipped model refitted on every window (--refit is implied). The paper's
models stay available by name.

`--data` is a session directory, a directory of sessions, or one of the authors'
CSV files (imported on the fly). The run directory holds:

    checkpoint.pt   torch.save dict: model_name, model_kwargs, state_dict, norm_mean,
                    norm_std (per input column, dBm), bin_edges (metres), window,
                    node_ids (input column order, target first), node_roles, tick_s,
                    data_fingerprint, protocol, metrics
    config.json     the full training configuration
    metrics.json    the protocol's metrics (overall, per session, per fold), curves
    *.png           accuracy and E over iterations, error CDF, predicted vs true distance

Under `blocked` and `loso` every fold trains its own model (normalisation and bins
refitted on the fold's training part); metrics pool the folds' test predictions and
the checkpoint holds the last fold's model, or with `--refit` one more model trained
the same way on every window (the metrics then describe the recipe, measured on
data each fold's model never saw).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from host.core.cli import make_parser, run_tool
from host.core.errors import InputError
from host.learning.checkpoint import save_run
from host.learning.dataset import DEFAULT_WINDOW
from host.learning.models import MODELS
from host.learning.splits import PROTOCOLS
from host.learning.training import (
    DEFAULT_RECIPE,
    LR_SCHEDULES,
    MODEL_WINDOWS,
    TrainConfig,
    default_config,
    load_windows,
    run_protocol,
    set_determinism,
    summarise,
)

TOOL = "host.train"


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
    p.add_argument("--protocol", default=d.protocol, choices=PROTOCOLS)
    p.add_argument("--iterations", type=int, default=d.iterations)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--lr-schedule", default=d.lr_schedule, choices=LR_SCHEDULES,
                   help="constant (the paper's) or cosine decay to 0 over the iterations")
    p.add_argument("--clip-norm", type=float, default=d.clip_norm)
    p.add_argument("--weight-decay", type=float, default=d.weight_decay)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--window", type=int, default=None,
                   help=f"ticks per window W (default {d.window}; ctxridge: "
                        f"{MODEL_WINDOWS['ctxridge']})")
    p.add_argument("--kernel", type=int, default=d.kernel, help="median kernel on distance")
    p.add_argument("--bins", type=int, default=d.n_bins)
    p.add_argument("--folds", type=int, default=d.n_folds, help="blocked: number of folds")
    p.add_argument("--adapt-s", type=float, default=d.adapt_s,
                   help="loso: seconds of the held-out session used for adaptation")
    p.add_argument("--loso-groups", type=int, default=d.loso_groups, metavar="G",
                   help="loso: deal the sessions (name order) into G folds, session i into "
                        "fold i mod G (default 0: one session per fold)")
    p.add_argument("--track", action="store_true",
                   help="score the forward filter's estimate and fit its interval's "
                        "calibration too (stored with the model; the default recipe "
                        "always does)")
    p.add_argument("--refit", action="store_true",
                   help="after the folds, train the checkpoint's model on every window")
    p.add_argument("--eval-every", type=int, default=d.eval_every,
                   help="iterations between test evaluations (for the curves)")
    p.add_argument("--threads", type=int, default=d.threads)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="model keyword argument, e.g. --set cells=[32,64] (repeatable)")
    p.add_argument("--out", type=Path, default=Path("runs/latest"), help="run directory")
    p.add_argument("--no-plots", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_tool(TOOL, lambda: _train(args))


def _train(args: argparse.Namespace) -> int:
    if args.model == DEFAULT_RECIPE:
        return _train_default(args)
    cfg = TrainConfig(model=args.model, model_kwargs=_parse_kwargs(args.set),
                      protocol=args.protocol, iterations=args.iterations,
                      batch_size=args.batch_size, lr=args.lr,
                      lr_schedule=args.lr_schedule, clip_norm=args.clip_norm,
                      weight_decay=args.weight_decay, seed=args.seed,
                      window=args.window or MODEL_WINDOWS.get(args.model, DEFAULT_WINDOW),
                      kernel=args.kernel, n_bins=args.bins, n_folds=args.folds,
                      adapt_s=args.adapt_s, loso_groups=args.loso_groups,
                      refit=args.refit, eval_every=args.eval_every, track=args.track,
                      threads=args.threads)
    return _run(args, cfg)


def _train_default(args: argparse.Namespace) -> int:
    """The default recipe: its contexts follow the data's tick, so read the data first."""
    from host.learning.dataset import load_sessions, prepare_session

    series = [prepare_session(s, args.kernel) for s in load_sessions(args.data)]
    tick = float(np.median([s.tick_s for s in series]))
    cfg = default_config(tick, protocol=args.protocol, seed=args.seed, kernel=args.kernel,
                         n_bins=args.bins, n_folds=args.folds, adapt_s=args.adapt_s,
                         loso_groups=args.loso_groups, refit=True, threads=args.threads)
    if args.window:
        raise InputError("--window does not apply to the default recipe (its window is "
                         "48 s of the data's ticks)")
    return _run(args, cfg)


def _run(args: argparse.Namespace, cfg: TrainConfig) -> int:
    set_determinism(cfg.seed, cfg.threads)
    series, windows = load_windows(args.data, cfg.window, cfg.kernel, cfg.reference_settle_s)
    result = run_protocol(windows, cfg)
    metrics = summarise(result, cfg.seed)
    save_run(args.out, result, series, metrics, plots=not args.no_plots)
    print(summary_line(cfg.name, cfg.protocol, metrics["overall"], metrics["constant"])
          + f"  -> {args.out}")
    return 0


def summary_line(model: str, protocol: str, scores: dict[str, Any],
                 constant: dict[str, Any]) -> str:
    """One line: every figure of the model beside the constant's on the same windows."""
    def pair(key: str, fmt: str) -> str:
        return (f"{format(scores[key]['value'], fmt)} (constant "
                f"{format(constant[key]['value'], fmt)})")
    line = (f"{model} [{protocol}] bin accuracy {pair('bin_accuracy', '.1%')}  "
            f"E {pair('e_cm', '.2f')} cm  MAE {pair('mae_cm', '.1f')} cm")
    cov = scores.get("interval_coverage")
    if cov:
        line += (f"  {scores['interval']:.0%} interval covers {cov['value']:.1%}  "
                 f"ECE {scores['ece']['value']:.3f}")
    return line


if __name__ == "__main__":
    sys.exit(main())
