"""Every model and baseline under every protocol, per session: the paper's Table II and more.

    python -m host.evaluate --data ../shared/datasets/sankhe2019 --out report.md --json r.json

For each session (paper, blocked) or the set of sessions (loso), each model is trained
with host.learning.protocol's code on each split and each baseline is fitted on the same splits.
Every row names its protocol, and the constant training-mean baseline scored on the
same test windows stands next to every figure. Results accumulate in --json: a row
already there (same session, protocol, model, iterations, window, adaptation, seed and
data fingerprint) is reused rather than retrained, so a long evaluation can be run in
parts.

    python -m host.evaluate --onnx models/lstm.onnx --data ../shared/datasets/sankhe2019

trains nothing: it replays each recording through an exported model at the model's tick
(rows held, as the coordinator holds a node's latest value) and prints per session the
model's MAE beside its own constant prediction's, the correlation of estimate and truth
and the bin accuracy, with block-bootstrap intervals (protocol `sim-to-real`,
host/evaluate/sim_to_real.py). Its rows join --json like the others.

    python -m host.evaluate --heading-sim [--onnx models/lstm.onnx] [--sessions 5]

trains nothing and needs no --data: fresh simulated sessions in layouts and mounts
the model never saw (protocol `loso`), each replayed without heading, with the
robot's heading and a pattern learned label-free, with the simulator's own heading
term removed (a bound), and through the direction-aware filter; per session and
pooled, MAE beside the constant and the plain estimator, 80 % interval coverage and
how soon the label-free pattern settles (host/evaluate/heading.py).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from host.core.cli import (
    make_parser,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    run_tool,
)
from host.core.errors import InputError
from host.learning.baselines import BASELINES
from host.learning.config import TrainConfig
from host.learning.dataset import DEFAULT_KERNEL, load_sessions, prepare_session
from host.learning.evaluation import (
    RECIPES,
    curve_table,
    evaluate,
    markdown,
    paper_comparison,
)
from host.learning.models import MODELS
from host.learning.splits import PROTOCOLS
from host.learning.training import set_determinism

TOOL = "host.evaluate"
DEFAULT_ONNX = Path(__file__).resolve().parents[2] / "models" / "lstm.onnx"


def _parse_iterations(items: list[str]) -> dict[str, int]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in MODELS:
            raise InputError(f"--model-iterations expects MODEL=N with MODEL in "
                             f"{', '.join(MODELS)}, got {item!r}")
        try:
            out[name] = positive_int(value)
        except argparse.ArgumentTypeError:
            raise InputError(f"--model-iterations: {value!r} is not a positive whole "
                             "number") from None
    return out


def build_parser() -> argparse.ArgumentParser:
    p = make_parser(TOOL, __doc__)
    p.add_argument("--onnx", type=Path, metavar="MODEL",
                   help="score this exported model on --data instead of training anything "
                        "(protocol sim-to-real)")
    p.add_argument("--data",
                   help="session dir, dir of sessions, or an authors' CSV file (required "
                        "unless --heading-sim)")
    p.add_argument("--heading-sim", action="store_true",
                   help="score heading-aware and direction-aware tracking of the --onnx "
                        "model on fresh simulated sessions instead")
    p.add_argument("--direction", action="store_true",
                   help="with --onnx: the direction-aware filter beside the plain one on "
                        "--data's recordings (report only)")
    p.add_argument("--boards", type=positive_int, nargs="+", metavar="K",
                   help="--heading-sim: instead, how much a target of K boards facing "
                        "different ways shrinks the heading term (e.g. --boards 1 2 4)")
    p.add_argument("--sessions", type=positive_int, default=5,
                   help="--heading-sim: how many sessions")
    p.add_argument("--minutes", type=positive_float, default=30.0,
                   help="--heading-sim: minutes per session")
    p.add_argument("--protocols", nargs="+", default=list(PROTOCOLS), choices=PROTOCOLS)
    p.add_argument("--models", nargs="*", default=["default", "lstm", "cnn", "fcn", "ctxridge"],
                   choices=[*RECIPES, *sorted(MODELS)],
                   help="models and recipes: 'default' is exactly what host.train trains "
                        "with no --model (tracker, calibration and reference level "
                        "included); 'default-noref' the same without the reference level")
    p.add_argument("--baselines", nargs="*", default=list(BASELINES), choices=list(BASELINES))
    p.add_argument("--iterations", type=positive_int, default=3000,
                   help="training iterations per fold")
    p.add_argument("--model-iterations", nargs="*", default=[], metavar="MODEL=N",
                   help="per-model override, e.g. lstm=8000")
    p.add_argument("--batch-size", type=positive_int, default=1024)
    p.add_argument("--lr", type=positive_float, default=1e-4)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--adapt-s", type=non_negative_float, nargs="+", default=[0.0],
                   help="loso: seconds of the held-out session used for adaptation (several "
                        "values: one loso run each, e.g. 0 30 60)")
    p.add_argument("--eval-every", type=positive_int, default=250)
    p.add_argument("--threads", type=positive_int, default=2)
    p.add_argument("--kernel", type=positive_int, default=DEFAULT_KERNEL)
    p.add_argument("--out", type=Path, help="write the markdown report here")
    p.add_argument("--json", type=Path, help="accumulate result rows here (reused on rerun)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--report-only", action="store_true",
                   help="train nothing: render the report from the rows already in --json")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_tool(TOOL, lambda: _evaluate(args))


def _read_rows(path: Path | None) -> list[dict[str, Any]]:
    """The rows an earlier run left in --json (none if the file does not exist)."""
    if path is None or not path.is_file():
        return []
    try:
        rows = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not a JSON list of result rows ({exc})", path) from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise InputError("not a JSON list of result rows", path)
    return rows


def _evaluate_onnx(args: argparse.Namespace) -> int:
    from host.evaluate.sim_to_real import evaluate_onnx, markdown, merge_rows

    if not args.onnx.is_file():
        raise InputError("no such model file", args.onnx)
    rows = evaluate_onnx(args.onnx, Path(args.data), args.kernel, seed=args.seed)
    if args.json:
        args.json.write_text(json.dumps(merge_rows(_read_rows(args.json), rows), indent=1)
                             + "\n")
    return _publish(args, f"{args.onnx} on {args.data} (protocol `sim-to-real`: replayed at "
                          "the model's tick, rows held; 95 % block-bootstrap intervals)",
                    markdown(rows))


def _publish(args: argparse.Namespace, title: str, table: str) -> int:
    """A report (a `## title` over its table) on stdout, and into --out when given."""
    report = f"## {title}\n\n{table}"
    if args.out:
        args.out.write_text(report + "\n")
    print(report)
    return 0


def _evaluate_direction(args: argparse.Namespace) -> int:
    from host.evaluate.heading import direction_on_recording
    from host.evaluate.heading_report import recordings_markdown
    from host.runtime.onnx_model import load_model

    if not args.onnx.is_file():
        raise InputError("no such model file", args.onnx)
    model = load_model(args.onnx, threads=1)
    results = [(s.name, direction_on_recording(model, s.ticks, args.kernel))
               for s in load_sessions(args.data)]
    return _publish(args, f"{args.onnx} on {args.data}: the direction-aware filter beside "
                          "the plain one (protocol `sim-to-real`, each recorded row scored "
                          "once; the constant is the model's training mean)",
                    recordings_markdown(results))


def _boards(args: argparse.Namespace, scenario: Any) -> int:
    from host.evaluate.heading import (
        EVAL_DAYS,
        EVAL_SEED_BASE,
        boards_study,
        make_session,
    )
    from host.evaluate.heading_report import boards_markdown

    sessions = [make_session(scenario, EVAL_DAYS[k % len(EVAL_DAYS)], EVAL_SEED_BASE + k,
                             args.minutes) for k in range(args.sessions)]
    return _publish(args, f"The heading term of a target of several boards facing different "
                          f"ways, fused (the mean of their RSSI), over {args.sessions} simulated "
                          f"sessions of {args.minutes:g} min, 200 antenna draws each",
                    boards_markdown(boards_study(scenario, sessions, args.boards)))


def _evaluate_heading(args: argparse.Namespace) -> int:
    from host.evaluate.heading import run_heading_evaluation
    from host.evaluate.heading_report import heading_markdown
    from host.runtime.onnx_model import load_model
    from host.sim.scenario import load_scenario

    if args.boards:
        return _boards(args, load_scenario(None))
    onnx = args.onnx or DEFAULT_ONNX
    if not onnx.is_file():
        raise InputError("no such model file", onnx)
    model = load_model(onnx, threads=1)
    if model.meta.constant_prediction_m is None:
        raise InputError("the model's metadata has no constant_prediction_m", onnx)

    def progress(name: str) -> None:
        if not args.quiet:
            print(f"  scored {name}", file=sys.stderr, flush=True)

    reports = run_heading_evaluation(model, load_scenario(None), args.sessions, args.minutes,
                                     progress=progress)
    return _publish(args, f"{onnx} with and without heading on {args.sessions} simulated "
                          f"sessions of {args.minutes:g} min in unseen layouts and mounts "
                          "(protocol `loso`; the constant is the model's training mean)",
                    heading_markdown(reports))


def _evaluate(args: argparse.Namespace) -> int:
    if args.heading_sim:
        return _evaluate_heading(args)
    if args.data is None:
        raise InputError("--data is required (unless --heading-sim)")
    if args.onnx is not None and args.direction:
        return _evaluate_direction(args)
    if args.onnx is not None:
        return _evaluate_onnx(args)
    iterations = _parse_iterations(args.model_iterations)
    set_determinism(args.seed, args.threads)
    series = [prepare_session(s, args.kernel) for s in load_sessions(args.data)]
    existing = _read_rows(args.json)

    def save(rows: list[dict[str, Any]]) -> None:
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1) + "\n")

    # patience 0: every model trains its fixed iterations, as the documented tables (and
    # the paper's protocol) do; host.train stops early by default
    base = TrainConfig(iterations=args.iterations, batch_size=args.batch_size, lr=args.lr,
                       seed=args.seed, eval_every=args.eval_every, threads=args.threads,
                       kernel=args.kernel, patience=0)
    rows = existing if args.report_only else evaluate(
        series, args.protocols, args.models, args.baselines, iterations, base, args.adapt_s,
        existing, save, progress=not args.quiet)
    return _publish(args, "Paper's Table II beside our LSTM (protocol `paper`)",
                    paper_comparison(rows) + "\n## Test accuracy and E against iterations "
                    "(protocol `paper`)\n\n" + curve_table(rows) + "\n" + markdown(rows))


if __name__ == "__main__":
    sys.exit(main())
