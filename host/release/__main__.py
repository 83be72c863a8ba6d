"""`python -m host.release`: rebuild the shipped model from its recipe (`make model`).

Simulates the recipe's training sessions, trains and refits the model, exports it
with its parity check, and scores it on layouts it never saw (through the firmware
SIL) and on the bundled demo, each beside the constant baseline over the same ticks.
The recipe is a data file (by default models/recipes/shipped.json); the figures land in
WORK/card.json, which models/README.md quotes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from host.core.cli import make_parser, positive_int, run_tool
from host.release.parallel import available_cores
from host.release.recipe import DEFAULT_RECIPE, load_recipe
from host.release.shipped import ReleaseError, build

TOOL = "host.release"


def build_parser() -> argparse.ArgumentParser:
    p = make_parser(TOOL, __doc__)
    p.add_argument("--recipe", type=Path, default=DEFAULT_RECIPE, help="recipe JSON file")
    p.add_argument("--out", type=Path, default=Path("models/lstm.onnx"), help="ONNX to write")
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    p.add_argument("--work", type=Path, default=Path("build/model"),
                   help="simulated sessions, the training run, the held-out recordings, "
                        "card.json")
    p.add_argument("--minutes", type=float, default=None,
                   help="simulated minutes per training day; None: the recipe's")
    p.add_argument("--heldout-minutes", type=float, default=None,
                   help="minutes of each unseen layout; None: the recipe's")
    p.add_argument("--jobs", type=positive_int, default=available_cores(),
                   help="cores for the independent steps: the simulated sessions and the "
                        "folds' fits that many at a time, the held-out layouts all at once "
                        "sharing them (when above 1); the same bytes for any number")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_tool(TOOL, lambda: _release(args))


def _release(args: argparse.Namespace) -> int:
    recipe = load_recipe(args.recipe)
    if args.out.exists() and not args.force:
        raise ReleaseError(f"{args.out}: exists (use --force to replace it)")
    for name in ("minutes", "heldout_minutes"):
        value = getattr(args, name)
        if value is not None and value <= 0:
            raise ReleaseError(f"--{name.replace('_', '-')} must be positive, got {value}")
    card = build(recipe, args.out, args.work, args.minutes, args.heldout_minutes,
                 jobs=args.jobs)
    protocol = recipe.train.protocol
    b, h = card[protocol], card["held_out"]
    print(f"parity: {card['parity']}")
    print(f"{protocol}, {recipe.train.loso_groups or 'one session per'} groups "
          f"(days {card['train_days']}): LSTM MAE {b['lstm']['mae_cm']['value']:.1f} cm, "
          f"constant {b['constant']['mae_cm']['value']:.1f} cm")
    for day, d in h["per_day"].items():
        print(f"held-out layout {day} via SIL + runtime replay: LSTM MAE "
              f"{d['lstm_mae_cm']:.1f} cm, constant {d['constant_mae_cm']:.1f} cm "
              f"({d['n']} estimates)")
    print(f"held-out layouts {h['days']} pooled: LSTM MAE {h['lstm_mae_cm']:.1f} cm, "
          f"constant {h['constant_mae_cm']:.1f} cm ({h['n']} estimates)")
    d = card["demo"]
    print(f"bundled demo via SIL + runtime replay: LSTM MAE {d['lstm_mae_cm']:.1f} cm, "
          f"constant {d['constant_mae_cm']:.1f} cm ({d['n']} estimates); bins used: "
          f"{d['bin_spread']}")
    t = card["timings"]
    print("stages: " + ", ".join(f"{k.removesuffix('_s')} {v:.0f} s" for k, v in t.items()
                                 if k.endswith("_s") and k != "total_s")
          + f" ({t['jobs']} jobs)")
    print(f"wrote {args.out} and {args.work / 'card.json'} in {t['total_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
