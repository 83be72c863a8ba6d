"""`python -m host.infer --onnx models/lstm.onnx [SOURCE]`: live distance estimates.

Sources: `--port PORT` (a device path, a glob, a pyserial URL, or `auto` to find
the coordinator among USB serial adapters; repeat `--port` to read several
coordinators at once, one estimate stream per target across all of them and still
one onnxruntime call per tick), `--replay RECORDING` (a session
directory or a raw.bin file; real time, `--speed X` or `--fast`), `--sim` (a
fresh simulated session pushed through the firmware's SIL build). With no
source the bundled demo recording is replayed in real time: a new session in a
furniture layout the shipped model was trained on (simulated day 0, seed 11),
the way a lab uses it in its own room. `--sim` defaults to day 3, a layout the
model never saw (its "new room" case; see models/README.md).

Exit status: 0 at the end of a recording or on Ctrl-C, 2 for a model file or a
source that cannot be used (one line on stderr, before any data is read).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from host.core.cli import make_parser, report_error
from host.core.session import META_FILE, SessionError, SessionMeta, read_meta
from host.link.detect import DEFAULT_BAUD
from host.link.merge import MergedSource
from host.link.replay import ReplaySource
from host.link.serial_port import SerialSource
from host.link.source import LinkError, Source, monotonic_clock
from host.runtime.estimator import DEFAULT_MAX_AGE_S, DEFAULT_STALE_AFTER_S, LiveEstimator
from host.runtime.onnx_model import DistanceModel, ModelError, load_model
from host.runtime.output import (
    NO_TRUTH,
    CsvWriter,
    EstimateWriter,
    JsonLinesWriter,
    TextWriter,
    TruthColumns,
)
from host.runtime.runner import TickLoop, settle_heap
from host.runtime.truth import CameraTruth, RunningComparison, RunningError
from host.sim.sil_recording import SimulationError, simulate_recording

DEMO_RECORDING = Path(__file__).resolve().parent.parent / "data" / "demo"
DEFAULT_MODEL = Path("models/lstm.onnx")

TOOL = "host.infer"


def build_parser() -> argparse.ArgumentParser:
    p = make_parser(TOOL, __doc__)
    p.add_argument("--onnx", type=Path, default=DEFAULT_MODEL,
                   help="exported model (python -m export), default %(default)s")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--port", action="append", metavar="PORT",
                     help="serial device, glob or pyserial URL; 'auto' to detect. Repeat "
                          "for several coordinators: a target on the k-th extra port "
                          "(k = 1, 2, ...) is numbered k*256 + its id")
    src.add_argument("--replay", type=Path, metavar="RECORDING",
                     help="session directory or raw.bin to play back")
    src.add_argument("--sim", action="store_true",
                     help="simulate a session (host.sim + firmware SIL) and play it back")
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=float, default=1.0,
                      help="replay speed, 1 = real time (default)")
    pace.add_argument("--fast", action="store_true", help="replay as fast as possible")
    p.add_argument("--baud", type=int, default=DEFAULT_BAUD,
                   help="serial baud rate (default %(default)s)")
    p.add_argument("--stale-after", type=float, default=DEFAULT_STALE_AFTER_S, metavar="S",
                   help="a node silent this long marks estimates degraded (default %(default)s)")
    p.add_argument("--max-age", type=float, default=DEFAULT_MAX_AGE_S, metavar="S",
                   help="a window holding older data gives no estimate (default %(default)s)")
    p.add_argument("--no-track", action="store_true",
                   help="print the model's arg-max per window instead of the forward "
                        "filter's estimate (host.core.tracker)")
    p.add_argument("--interval", type=float, default=None, metavar="P",
                   help="stated central interval of the filtered estimate (default: the "
                        "model's, else 0.8)")
    p.add_argument("--json", action="store_true", help="JSON lines on stdout instead of text")
    p.add_argument("--out", type=Path, metavar="FILE.csv", help="also write every row as CSV")
    p.add_argument("--force", action="store_true", help="let --out replace an existing file")
    p.add_argument("--quiet", action="store_true", help="no per-tick lines, summary only")
    p.add_argument("--threads", type=int, default=None,
                   help="onnxruntime intra-op threads (default: all cores)")
    sim = p.add_argument_group("--sim options")
    sim.add_argument("--sim-day", type=int, default=3,
                     help="furniture layout (day) 0-15 (default %(default)s: a layout the "
                          "shipped model was NOT trained on, so expect it to do no better "
                          "than the constant; days 0-2 and 4-11 are the trained layouts)")
    sim.add_argument("--sim-minutes", type=float, default=1.0, help="default %(default)s")
    sim.add_argument("--sim-seed", type=int, default=7, help="default %(default)s")
    sim.add_argument("--sim-targets", type=int, default=1, help="target nodes (ids 0, 5, 6 ...)")
    return p


@dataclass
class SourcePlan:
    """What to read, how fast, and what the recording says about itself (if anything)."""

    source: Source
    paced: bool
    speed: float
    meta: SessionMeta | None
    directory: Path | None


def _recording_dir(path: Path) -> Path:
    return path if path.is_dir() else path.parent


def _plan(args: argparse.Namespace, scratch: Path) -> SourcePlan:
    speed = math.inf if args.fast else args.speed
    if speed <= 0:
        raise LinkError(f"--speed must be positive, got {args.speed}")
    if args.port is not None:
        return SourcePlan(_ports(args.port, args.baud), paced=True, speed=1.0, meta=None,
                          directory=None)
    if args.sim:
        recording = simulate_recording(scratch / "sim", day=args.sim_day,
                                       minutes=args.sim_minutes, seed=args.sim_seed,
                                       targets=args.sim_targets)
    else:
        recording = args.replay if args.replay is not None else DEMO_RECORDING
    if not recording.exists():
        raise LinkError(f"{recording}: no such recording")
    directory = _recording_dir(recording)
    meta = read_meta(directory) if (directory / META_FILE).is_file() else None
    source = ReplaySource(recording, speed=speed)
    return SourcePlan(source, paced=not math.isinf(speed), speed=speed, meta=meta,
                      directory=directory)


def _ports(ports: list[str], baud: int) -> SerialSource | MergedSource:
    """One coordinator, or several read at once on one clock (links in --port order)."""
    if len(ports) > 1 and "auto" in ports:
        raise LinkError("--port auto finds one coordinator; name every port when giving "
                        "several")
    clock = monotonic_clock()
    sources = [SerialSource(None if p == "auto" else p, baud=baud, clock=clock)
               for p in ports]
    return sources[0] if len(sources) == 1 else MergedSource(sources)


def _writers(args: argparse.Namespace, model: DistanceModel, labels: tuple[str, ...],
             csv_file: IO[str] | None) -> list[EstimateWriter]:
    edges = model.meta.bin_edges_m
    writers: list[EstimateWriter] = []
    if not args.quiet:
        writers.append(JsonLinesWriter(sys.stdout, edges) if args.json
                       else TextWriter(sys.stdout, edges))
    if csv_file is not None:
        writers.append(CsvWriter(csv_file, edges, labels))
    return writers


def _note(text: str) -> None:
    print(f"# {text}", file=sys.stderr, flush=True)


def _check_layout(model: DistanceModel, meta: SessionMeta | None) -> list[int]:
    """Target ids of the recording; warns when it lacks a reference node the model needs."""
    if meta is None:
        return [model.meta.node_ids[model.meta.target_column]]
    missing = [r for r in model.meta.reference_ids if r not in meta.reference_ids]
    if missing:
        _note(f"warning: the recording has no reference node {missing} that the model "
              "needs; its estimates will be absent")
    return list(meta.target_ids)


def run(args: argparse.Namespace) -> int:
    try:
        model = load_model(args.onnx, threads=args.threads)
    except ModelError as exc:
        report_error(TOOL, f"refused model: {exc}")
        return 2
    with tempfile.TemporaryDirectory(prefix="infer-") as scratch:
        csv_file = None
        try:
            plan = _plan(args, Path(scratch))
            targets = _check_layout(model, plan.meta)
            if args.interval is not None and not 0 < args.interval < 1:
                raise ValueError(f"--interval must lie between 0 and 1, got {args.interval}")
            estimator = LiveEstimator(model, args.stale_after, args.max_age, targets,
                                      track=not args.no_track, interval=args.interval)
            if args.out is not None and args.out.exists() and not args.force:
                raise ValueError(f"{args.out} exists (use --force to replace it)")
            plan.source.open()
            truth = None
            if plan.meta is not None and plan.directory is not None:
                truth = CameraTruth.from_session(plan.directory, plan.meta, model.meta.tick_s)
            csv_file = open(args.out, "w", newline="") if args.out else None
        except (LinkError, SessionError, SimulationError, ValueError, OSError) as exc:
            report_error(TOOL, exc)
            return 2
        _note(f"model {args.onnx} ({model.meta.model_name}; {_honest_metrics(model)}); "
              f"source {plan.source.description}"
              + ("; ground truth: camera.csv" if truth else ""))
        _note(f"estimates: {estimator.describe_tracking()}")
        try:
            return _loop(args, model, estimator, plan, truth, csv_file)
        finally:
            if csv_file is not None:
                csv_file.close()
            plan.source.close()


def _honest_metrics(model: DistanceModel) -> str:
    """The model's held-out MAE with its protocol, next to the constant baseline's."""
    def mae(metrics: object) -> str:
        value = metrics.get("mae_cm", {}) if isinstance(metrics, dict) else None
        value = value.get("value") if isinstance(value, dict) else value
        return f"{value:.1f} cm" if isinstance(value, (int, float)) else "n/a"

    m = model.meta.metrics
    return (f"{model.meta.protocol} MAE {mae(m)}, constant baseline "
            f"{mae(m.get('constant_baseline'))}")


def _loop(args: argparse.Namespace, model: DistanceModel, estimator: LiveEstimator,
          plan: SourcePlan, truth: CameraTruth | None, csv_file: IO[str] | None) -> int:
    writers = _writers(args, model, estimator.node_labels, csv_file)
    error = RunningComparison(model.meta.constant_prediction_m)
    spread = TrackedSpread()

    def on_tick(result) -> None:  # noqa: ANN001 - TickResult
        columns = NO_TRUTH
        if truth is not None:
            columns = TruthColumns(truth.target_id, truth.at(result.t_s), error)
            for i in np.flatnonzero(result.target_ids == truth.target_id).tolist():
                error.update(float(result.distance_m[i]), columns.truth_m)
                if result.raw_distance_m is not None:
                    spread.update(result, i, columns.truth_m)
        for w in writers:
            w.write(result, columns)

    loop = TickLoop(estimator, on_tick, on_event=_note)
    settle_heap()
    stop = threading.Event()
    interrupted = False
    try:
        if plan.paced:
            # Ticks are due on the source's clock: a port's own, a replay's recorded time.
            loop.run_paced(plan.source.items, stop, start_t_s=plan.source.clock(),
                           speed=plan.speed)
        else:
            loop.run_fast(plan.source.items(stop))
    except KeyboardInterrupt:
        interrupted = True
        stop.set()
    except (LinkError, OSError) as exc:
        report_error(TOOL, f"source failed: {exc}")
        return 2
    finally:
        for w in writers:
            w.close()
    _summary(loop, model, error, truth is not None, interrupted)
    if truth is not None and spread.raw.count:
        _note(spread.summary(estimator.tracker is not None))
    return 0


@dataclass
class TrackedSpread:
    """Against the camera: the unfiltered arg-max's running MAE beside the printed
    estimate's, the printed estimates' 5th-95th percentile spread beside the truth's,
    and how often the stated interval held the truth."""

    raw: RunningError = field(default_factory=RunningError)
    estimates: list[float] = field(default_factory=list)
    truths: list[float] = field(default_factory=list)
    covered: int = 0
    stated: int = 0

    def update(self, result, row: int, truth_m: float) -> None:  # noqa: ANN001 - TickResult
        estimate = float(result.distance_m[row])
        if not (math.isfinite(estimate) and math.isfinite(truth_m)):
            return
        self.raw.update(float(result.raw_distance_m[row]), truth_m)
        self.estimates.append(estimate)
        self.truths.append(truth_m)
        lo, hi = result.interval_lo_m, result.interval_hi_m
        if lo is not None and hi is not None and math.isfinite(float(lo[row])):
            self.stated += 1
            self.covered += int(float(lo[row]) <= truth_m <= float(hi[row]))

    def summary(self, tracked: bool) -> str:
        def width(values: list[float]) -> float:
            return float(np.percentile(values, 95) - np.percentile(values, 5))

        printed = "filtered" if tracked else "unfiltered"
        text = (f"unfiltered arg-max running MAE {self.raw.mae_m * 100:.1f} cm over the same "
                f"ticks; 5th-95th percentile spread of the {printed} estimates "
                f"{width(self.estimates):.2f} m, of the truth {width(self.truths):.2f} m")
        if self.stated:
            text += f"; stated interval held the truth {self.covered / self.stated:.1%}"
        return text


def _summary(loop: TickLoop, model: DistanceModel, error: RunningComparison, has_truth: bool,
             interrupted: bool) -> None:
    s = loop.stats
    frames, crc_failures = loop.frame_counts()
    ending = "interrupted" if interrupted else "end of source"
    _note(f"{ending}: {s.ticks} ticks, {s.estimates} estimates ({s.degraded} degraded), "
          f"{s.no_estimate} without estimate; {s.readings} readings "
          f"({s.invalid_readings} flagged invalid), {frames} frames, "
          f"{crc_failures} CRC failures; {model.calls} onnxruntime calls")
    if has_truth:
        if not error.count:
            _note("running MAE against the camera: n/a")
            return
        constant = (f"{error.constant.mae_m * 100:.1f} cm (it always says "
                    f"{error.constant_m:.2f} m)" if error.constant.count and error.constant_m
                    else "n/a (not in this model's metadata)")
        _note(f"running MAE against the camera: {error.model.mae_m * 100:.1f} cm over "
              f"{error.count} estimates; constant baseline over the same ticks: {constant}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except KeyboardInterrupt:  # Ctrl-C while loading or simulating: nothing to summarise
        _note("interrupted")
        return 0


if __name__ == "__main__":
    sys.exit(main())
