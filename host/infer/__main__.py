"""`python -m host.infer --onnx models/lstm.onnx [SOURCE]`: live distance estimates.

Sources: `--port PORT` (a device path, a glob, a pyserial URL, or `auto` to find
the coordinator among USB serial adapters; repeat `--port` to read several
coordinators at once, one estimate stream per target across all of them and still
one onnxruntime call per tick), `--replay RECORDING` (a session
directory or a raw.bin file; real time, `--speed X` or `--speed max`), `--sim` (a
fresh simulated session pushed through the firmware's SIL build). With no
source the bundled demo recording is replayed in real time: a new session in a
furniture layout the shipped model was trained on (simulated day 0, seed 11),
the way a lab uses it in its own room. `--sim` defaults to day 3, a layout the
model never saw (its "new room" case; see models/README.md).

Live outputs besides the terminal (docs/integration.md): `--mqtt URL [--site NAME]
[--mqtt-rate HZ]` publishes each target's state with Home Assistant discovery, `--web
[HOST:]PORT` serves a live page (loopback unless HOST is given).

On a terminal the estimates are one status line per target, redrawn in place under
a legend; piped, or with `--lines`, every tick prints its full line per target. The
summary at the end goes to stdout (to stderr with `--json`, whose stdout is JSON only).

Garbage is refused: a reading outside the chip's range (-100..-1 dBm; +31 is the
ESP8266's failure value) is never used whatever its flags, readings from nodes the
model has no place for (and, for a recording, targets its session.json does not
list) are ignored and counted in the summary, and a recording that cannot supply
every reference node the model needs is refused before the loop starts; a port,
once no valid reading from one of them has come within `--node-wait` seconds.
`p=` on each line is the model's softmax score of the printed bin: not calibrated,
so not the chance that the distance lies in that bin.

Exit status: 0 at the end of a recording or on Ctrl-C, 2 for a model file, a
source, a broker URL or a web address that cannot be used (one line on stderr,
before any data is read, or after --node-wait for a port).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from host.core.cli import make_parser, parse_speed, positive_float, positive_int, report_error
from host.core.defaults import HEADING_MAX_AGE_S, MAX_AGE_S, NODE_WAIT_S, STALE_AFTER_S
from host.core.errors import InputError
from host.core.limits import ARENA_MARGIN_M, SESSION_MAX_S, bounded_float
from host.core.session import META_FILE, SessionError, SessionMeta
from host.link.detect import DEFAULT_BAUD
from host.link.merge import MergedSource
from host.link.replay import ReplaySource
from host.link.serial_port import SerialSource
from host.link.source import LinkError, Source, monotonic_clock
from host.runtime import live
from host.runtime.console import ConsoleWriter
from host.runtime.estimator import (
    LiveEstimator,
    TickResult,
)
from host.runtime.heading_sources import HeadingInput, open_heading_input
from host.runtime.mqtt import MqttError, broker_from_args
from host.runtime.onnx_model import DistanceModel, ModelError, load_model
from host.runtime.output import (
    CsvWriter,
    EstimateWriter,
    JsonLinesWriter,
    OutputError,
    TextWriter,
    TruthColumns,
)
from host.runtime.run_source import SourceRun, recording_meta, run_source
from host.runtime.runner import settle_heap
from host.runtime.truth import CameraTruth, RunningComparison, RunningError
from host.runtime.web import WebError
from host.sim.sil_recording import DEMO_RECORDING, SimulationError, simulate_recording

DEFAULT_MODEL = Path("models/lstm.onnx")

TOOL = "host.infer"
_seconds = bounded_float(0.0, 3600.0, " s", low_ok=False)  # an hour's silence: no window


def build_parser() -> argparse.ArgumentParser:
    p = make_parser(TOOL, __doc__)
    p.add_argument("--onnx", type=Path, default=DEFAULT_MODEL,
                   help="exported model (python -m export)")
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
    pace.add_argument("--speed", type=parse_speed, default=1.0,
                      help="replay speed: a factor of real time, or 'max' (as fast as "
                           "possible)")
    pace.add_argument("--fast", action="store_true",
                      help="deprecated: the same as --speed max")
    p.add_argument("--baud", type=positive_int, default=DEFAULT_BAUD, help="serial baud rate")
    p.add_argument("--stale-after", type=_seconds, default=STALE_AFTER_S,
                   metavar="S", help="a node silent this long marks estimates degraded")
    p.add_argument("--max-age", type=_seconds, default=MAX_AGE_S, metavar="S",
                   help="a window holding older data gives no estimate")
    p.add_argument("--node-wait", type=_seconds, default=NODE_WAIT_S,
                   metavar="S", help="a port that has not given a valid reading from every "
                   "reference node the model needs this long after the first tick is "
                   "refused (exit 2)")
    p.add_argument("--no-track", action="store_true",
                   help="print the model's arg-max per window instead of the forward "
                        "filter's estimate (host.estimation.tracker)")
    p.add_argument("--interval", type=bounded_float(0.0, 1.0, low_ok=False), default=None,
                   metavar="P",
                   help="stated central interval of the filtered estimate (default: the "
                        "model's, else 0.8)")
    p.add_argument("--heading-from", metavar="FILE|-|mqtt",
                   help="a robot's own heading as well as its boards' gyros: a JSON-lines "
                        "file on the recording's clock, '-' for a live stream on stdin, or "
                        "'mqtt' for wifi-distance/<site>/<target>/heading on the --mqtt "
                        "broker (docs/integration.md)")
    p.add_argument("--heading-max-age", type=positive_float, default=HEADING_MAX_AGE_S,
                   metavar="S", help="a heading older than this is not used")
    p.add_argument("--json", action="store_true", help="JSON lines on stdout instead of text")
    p.add_argument("--lines", action="store_true",
                   help="on a terminal too, a full line per target per tick (instead of "
                        "one status line per target redrawn in place)")
    p.add_argument("--out", type=Path, metavar="FILE.csv", help="also write every row as CSV")
    p.add_argument("--force", action="store_true", help="let --out replace an existing file")
    p.add_argument("--quiet", action="store_true", help="no per-tick lines, summary only")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="onnxruntime intra-op threads (default: all cores)")
    live.add_arguments(p)  # --mqtt, --site, --mqtt-rate, --mqtt-raw, TLS, --web
    sim = p.add_argument_group("--sim options")
    sim.add_argument("--sim-day", type=int, default=3,
                     help="furniture layout (day) 0-15 (the default is a layout the "
                          "shipped model was NOT trained on, so expect it to do no better "
                          "than the constant; days 0-2 and 4-11 are the trained layouts)")
    sim.add_argument("--sim-minutes", type=bounded_float(0.0, SESSION_MAX_S / 60, " min",
                                                         low_ok=False),
                     default=1.0, help="session length")
    sim.add_argument("--sim-seed", type=int, default=7, help="session seed")
    sim.add_argument("--sim-targets", type=positive_int, default=1,
                     help="target nodes (ids 0, 5, 6 ...)")
    return p


@dataclass
class SourcePlan:
    """What to read, how fast, and what the recording says about itself (if anything)."""

    source: Source
    paced: bool
    speed: float
    meta: SessionMeta | None
    directory: Path | None


def _plan(args: argparse.Namespace, scratch: Path) -> SourcePlan:
    speed = math.inf if args.fast else args.speed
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
    directory, meta = recording_meta(recording)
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


def _console(args: argparse.Namespace) -> bool:
    """Status lines redrawn in place: text output to a terminal, unless --lines."""
    return not (args.quiet or args.json or args.lines) and sys.stdout.isatty()


def _writers(args: argparse.Namespace, model: DistanceModel, labels: tuple[str, ...],
             csv_file: IO[str] | None) -> list[EstimateWriter]:
    edges = model.meta.bin_edges_m
    writers: list[EstimateWriter] = []
    if _console(args):
        writers.append(ConsoleWriter(sys.stdout, edges, labels))
    elif not args.quiet:
        writers.append(JsonLinesWriter(sys.stdout, edges) if args.json
                       else TextWriter(sys.stdout, edges))
    if csv_file is not None:
        writers.append(CsvWriter(csv_file, edges, labels))
    return writers


def _note(text: str) -> None:
    print(f"# {text}", file=sys.stderr, flush=True)


def _check_layout(model: DistanceModel, meta: SessionMeta | None,
                  where: Path | None) -> list[int]:
    """Target ids of the recording; refuses one whose session.json lacks a reference node
    the model needs (every estimate would be absent)."""
    if meta is None:
        return [model.meta.node_ids[model.meta.target_column]]
    missing = [r for r in model.meta.reference_ids if r not in meta.reference_ids]
    if missing:
        raise LinkError(f"{where / META_FILE if where else 'the recording'}: no reference "
                        f"node {', '.join(map(str, missing))} that the model needs "
                        f"(its layout: {model.meta.node_ids}): it could give no estimate")
    if not meta.target_ids:
        raise LinkError(f"{where / META_FILE if where else 'the recording'}: no target node")
    return list(meta.target_ids)


def _check_stream(model: DistanceModel, source: ReplaySource, targets: list[int]) -> None:
    """A recording must supply every reference the model needs and one of its targets
    with at least one valid reading, or no estimate could ever be made."""
    seen = source.reporting_nodes()
    missing = [r for r in model.meta.reference_ids if r not in seen["reference"]]
    if missing:
        raise LinkError(f"{source.path}: reference node {', '.join(map(str, missing))} "
                        "never sends a valid reading, and the model needs it: no estimate "
                        "could be made")
    if not seen["target"] & set(targets):
        raise LinkError(f"{source.path}: no valid reading from target node(s) "
                        f"{', '.join(map(str, targets))}: no estimate could be made")


def run(args: argparse.Namespace) -> int:
    try:
        model = load_model(args.onnx, threads=args.threads)
    except ModelError as exc:
        report_error(TOOL, f"refused model: {exc}")
        return 2
    with tempfile.TemporaryDirectory(prefix="infer-") as scratch:
        csv_file, heading = None, None
        try:
            plan = _plan(args, Path(scratch))
            targets = _check_layout(model, plan.meta, plan.directory)
            if args.interval is not None and not 0 < args.interval < 1:
                raise InputError(f"--interval must lie between 0 and 1, got {args.interval}")
            if args.heading_from is not None:
                heading = open_heading_input(
                    args.heading_from, plan.source.clock, args.heading_max_age,
                    lambda: broker_from_args(args) if args.mqtt else None, args.site, _note)
            estimator = LiveEstimator(model, args.stale_after, args.max_age, targets,
                                      only_targets=targets if plan.meta else None,
                                      track=not args.no_track, interval=args.interval,
                                      headings=[heading.source] if heading else [],
                                      heading_max_age_s=args.heading_max_age)
            if args.out is not None and args.out.exists() and not args.force:
                raise ValueError(f"{args.out} exists (use --force to replace it)")
            plan.source.open()
            if isinstance(plan.source, ReplaySource):
                _check_stream(model, plan.source, targets if plan.meta else
                              sorted(plan.source.reporting_nodes()["target"]))
            truth = None
            if plan.meta is not None and plan.directory is not None:
                truth = CameraTruth.from_session(plan.directory, plan.meta, model.meta.tick_s)
            csv_file = open(args.out, "w", newline="") if args.out else None
        except (LinkError, SessionError, SimulationError, ValueError, OSError) as exc:
            if heading is not None:
                heading.close()
            report_error(TOOL, exc)
            return 2
        for line in getattr(plan.source, "damage", []):  # a replay's damaged records
            _note(f"warning: {line}")
        _note(f"model {args.onnx} ({model.meta.model_name}; {_honest_metrics(model)}); "
              f"source {plan.source.description}"
              + ("; ground truth: camera.csv" if truth else "")
              + (f" ({truth.outside_arena} fixes outside the arena, +{ARENA_MARGIN_M:g} m, "
                 "ignored)" if truth and truth.outside_arena else ""))
        _note(f"estimates: {estimator.describe_tracking()}")
        _note(f"heading: the boards' gyros{' and ' + heading.description if heading else ''}"
              f", used up to {args.heading_max_age:g} s old")
        try:
            return _loop(args, model, estimator, plan, truth, csv_file, heading)
        finally:
            if csv_file is not None:
                with contextlib.suppress(OSError):  # a failed write was said by its writer
                    csv_file.close()
            if heading is not None:
                heading.close()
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
          plan: SourcePlan, truth: CameraTruth | None, csv_file: IO[str] | None,
          heading: HeadingInput | None = None) -> int:
    writers = _writers(args, model, estimator.node_labels, csv_file)
    try:
        sinks = live.open_outputs(args, model, plan.meta, truth, _note)
    except (MqttError, WebError) as exc:
        report_error(TOOL, exc)
        return 2
    writers += sinks

    spread = TrackedSpread()

    def on_tick(result: TickResult, columns: TruthColumns) -> None:
        check_nodes(result.t_s)
        if truth is not None and result.raw_distance_m is not None:
            for i in np.flatnonzero(result.target_ids == truth.target_id).tolist():
                spread.update(result, i, columns.truth_m)
        for w in writers:
            w.write(result, columns)

    console = next((w for w in writers if isinstance(w, ConsoleWriter)), None)

    def on_event(text: str) -> None:
        if console is None:
            _note(text)
            return
        console.pause()  # the note goes where the status block was; the block below it
        _note(text)
        console.resume()

    wait_until = [math.nan]  # a port's deadline for every reference node, source clock

    def check_nodes(t_s: float) -> None:
        if args.port is None or wait_until[0] == math.inf:
            return
        if math.isnan(wait_until[0]):
            wait_until[0] = t_s + args.node_wait
        elif t_s >= wait_until[0]:
            unheard = estimator.unheard_references()
            if not estimator.target_heard():
                raise LinkError(f"no valid reading from any target node within --node-wait "
                                f"{args.node_wait:g} s of the first tick")
            if unheard:
                raise LinkError(f"no valid reading from reference node(s) "
                                f"{', '.join(map(str, unheard))} within --node-wait "
                                f"{args.node_wait:g} s of the first tick; the model needs "
                                "them")
            wait_until[0] = math.inf

    settle_heap()
    try:
        # Ticks are due on the source's clock: a port's own, a replay's recorded time.
        run = run_source(model, plan.source, estimator, truth, on_tick, on_event=on_event,
                         paced=plan.paced, speed=plan.speed)
    except OutputError as exc:  # --out on a full disk: the rows before it are kept
        report_error(TOOL, exc)
        return 2
    except (LinkError, OSError) as exc:
        report_error(TOOL, f"source failed: {exc}")
        return 2
    finally:
        unwritten = _close_all(writers)
    if unwritten is not None:  # the last rows did not reach the disk
        report_error(TOOL, unwritten)
        return 2
    out = sys.stderr if args.json else sys.stdout
    tracked = (spread.summary(estimator.tracker is not None)
               if truth is not None and spread.raw.count else None)
    _summary(run, model.meta.tick_s, estimator.ignored_readings, out, tracked)
    for sink in sinks:  # how the live outputs fared: notes, like their connection news
        _note(sink.summary())
    s = run.stats
    _note(f"heading: {s.headings} gyro HEADING frames ({s.unusable_headings} not used: "
          "uncalibrated or faulty)" + (f"; {heading.summary()}" if heading and
                                      heading.summary() else ""))
    return 0


def _close_all(writers: list[EstimateWriter]) -> OutputError | None:
    """Close every writer; the first new write failure (one already said is not again)."""
    first = None
    for w in writers:
        try:
            w.close()
        except OutputError as exc:
            first = first or exc
    return first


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


def _summary(run: SourceRun, tick_s: float, ignored: int, out: IO[str],
             tracked: str | None = None) -> None:
    """The run summed up, on stdout (stderr when stdout carries JSON lines)."""
    def _note(text: str) -> None:
        print(f"# {text}", file=out, flush=True)

    s = run.stats
    ending = "interrupted" if run.interrupted else "end of source"
    _note(f"{ending}: {s.ticks} ticks, {s.estimates} estimates ({s.degraded} degraded), "
          f"{s.no_estimate} without estimate, {s.implausible} implausible; {s.readings} readings "
          f"({s.invalid_readings} invalid: flagged or outside the chip's range, "
          f"{s.implausible_readings} of them flagged valid; "
          f"{ignored} from nodes not in the layout, ignored), {run.frames} frames, "
          f"{run.crc_failures} CRC failures; {run.model_calls} onnxruntime calls")
    if run.has_truth:
        _note(_truth_line(run.comparison))
    if tracked is not None:  # the filter against the camera: unfiltered MAE, spreads
        _note(tracked)
    _note(f"tick time p50 {s.tick_percentile_ms(50):.2f} ms, p99 "
          f"{s.tick_percentile_ms(99):.2f} ms (model + outputs); {s.late_ticks} late ticks "
          f"(done more than one {tick_s * 1e3:.0f} ms tick after due)")


def _truth_line(error: RunningComparison) -> str:
    """The running MAE against the camera beside the constant's on the same ticks."""
    if not error.count:
        return "running MAE against the camera: n/a"
    constant = (f"{error.constant.mae_m * 100:.1f} cm (it always says "
                f"{error.constant_m:.2f} m)" if error.constant.count and error.constant_m
                else "n/a (not in this model's metadata)")
    return (f"running MAE against the camera: {error.model.mae_m * 100:.1f} cm over "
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
