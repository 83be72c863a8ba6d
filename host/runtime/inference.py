"""host.infer's run as one library call: load the model, plan the source and check it
can give estimates, open the writers and the live outputs, run every tick, sum up.

`run_inference(args, recording)` takes host.infer's parsed options (the live outputs'
flags are host.runtime.live's, read from the same namespace) and the recording to
replay (None for --port), or what makes it once the model is known to load (a
simulation); it returns the exit status or raises a WifiDistanceError (one line,
exit 2), as every tool's body does under host.core.cli.run_tool.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import tempfile
import threading
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

import numpy as np

from host.core.errors import InputError
from host.core.limits import ARENA_MARGIN_M
from host.core.session import SessionMeta
from host.estimation.antenna import read_antenna_file
from host.estimation.boards import parse_target_groups
from host.link.replay import ReplaySource
from host.link.source import LinkError
from host.runtime import live
from host.runtime.console import ConsoleWriter
from host.runtime.estimator import LiveEstimator, TickResult
from host.runtime.heading_sources import HeadingInput, open_heading_input
from host.runtime.interrupt import stop_requests
from host.runtime.mqtt import broker_from_args
from host.runtime.node_wait import NodeWait
from host.runtime.onnx_model import DistanceModel, ModelError, load_model
from host.runtime.output import (
    CsvWriter,
    EstimateWriter,
    JsonLinesWriter,
    OutputError,
    TextWriter,
    TruthColumns,
)
from host.runtime.run_source import SourceRun, run_source
from host.runtime.run_summary import TrackedSpread, honest_metrics, print_summary
from host.runtime.runner import settle_heap
from host.runtime.source_plan import (
    SourcePlan,
    check_layout,
    check_stream,
    plan_ports,
    plan_recording,
)
from host.runtime.truth import CameraTruth


def note(text: str) -> None:
    """A comment line on stderr (`# ...`): what the run is doing, never an estimate."""
    # one write, newline included: MQTT's thread notes too, and print's separate write of
    # the newline let two notes run into one line
    sys.stderr.write(f"# {text}\n")
    sys.stderr.flush()


def run_inference(args: argparse.Namespace,
                  recording: Path | Callable[[], Path] | None) -> int:
    """host.infer with its options `args` on `recording` (None: the ports of args.port)."""
    try:
        model = load_model(args.onnx, threads=args.threads)
    except ModelError as exc:
        raise ModelError(f"refused model: {exc}") from None
    if args.interval is not None and not 0 < args.interval < 1:
        raise InputError(f"--interval must lie between 0 and 1, got {args.interval}")
    if not 0 < args.stale_after <= args.max_age:
        raise InputError(f"need 0 < --stale-after ({args.stale_after}) <= --max-age "
                         f"({args.max_age})")
    speed = math.inf if args.fast else args.speed
    layout = getattr(args, "layout", None)
    if layout is not None and recording is not None:
        raise InputError("--layout is for --port: a recording's layout is its session.json")
    if callable(recording):
        recording = recording()
    plan = plan_ports(args.port, args.baud, layout) if recording is None else \
        plan_recording(recording, speed)
    targets = check_layout(model, plan.meta, plan.meta_file)
    if args.out is not None and args.out.exists() and not args.force:
        raise InputError(f"{args.out} exists (use --force to replace it)")
    antenna = read_antenna_file(args.antenna) if args.antenna else None
    groups = target_groups(args.target_group, plan.meta)
    merged = {n for g in groups for n in g[1:]}
    targets = [t for t in targets if t not in merged]
    heading = None if args.heading_from is None else open_heading_input(
        args.heading_from, plan.source.clock, args.heading_max_age,
        lambda: broker_from_args(args) if args.mqtt else None, args.site, note,
        live=recording is None, session=None if plan.meta is None or plan.directory is None
        else (plan.directory, plan.meta))
    try:
        estimator = LiveEstimator(model, args.stale_after, args.max_age, targets,
                                  only_targets=targets if plan.meta else None,
                                  track=not args.no_track, interval=args.interval,
                                  headings=[heading.source] if heading else [],
                                  heading_max_age_s=args.heading_max_age,
                                  antenna=antenna, target_groups=groups)
        plan.source.open()
    except BaseException:
        if heading is not None:
            heading.close()
        raise
    try:
        if isinstance(plan.source, ReplaySource):
            check_stream(model, plan.source, targets if plan.meta else
                         sorted(plan.source.reporting_nodes()["target"]))
        truth = None
        if plan.meta is not None and plan.directory is not None:
            truth = CameraTruth.from_session(plan.directory, plan.meta, model.meta.tick_s)
        with _csv(args.out) as csv_file:
            for line in getattr(plan.source, "damage", []):  # a replay's damaged records
                note(f"warning: {line}")
            note(f"model {args.onnx} ({model.meta.model_name}; {honest_metrics(model)}); "
                 f"source {plan.source.description}"
                 + ("; ground truth: camera.csv" if truth else "")
                 + (f" ({truth.outside_arena} fixes outside the arena, +{ARENA_MARGIN_M:g} "
                    "m, ignored)" if truth and truth.outside_arena else ""))
            note(f"estimates: {estimator.describe_tracking()}")
            if plan.is_port:
                note(_targets_line(plan, targets))
            note(f"heading: the boards' gyros{' and ' + heading.description if heading else ''}"
                 f", each heading used until it is {args.heading_max_age:g} s old; the "
                 "antenna pattern "
                 + (f"from {args.antenna} ({antenna.peak_to_peak_db():.1f} dB peak to peak)"
                    if antenna is not None else "learned as the session runs, starting "
                    "flat (--antenna FILE gives a measured one)"))
            if model.meta.heading_corrected and heading is None:
                note("note: this model was trained on heading-corrected target RSSI "
                     "(heading_corrected): without a heading (--heading-from, or a board's "
                     "gyro) its target is read uncorrected, as in no session it trained on")
            return _loop(args, model, estimator, plan, truth, csv_file, heading)
    finally:
        if heading is not None:
            heading.close()
        plan.source.close()


class _csv:
    """--out's file (or nothing), closed however the run ends."""

    def __init__(self, path: Path | None) -> None:
        self.file: IO[str] | None = open(path, "w", newline="") if path else None

    def __enter__(self) -> IO[str] | None:
        return self.file

    def __exit__(self, *exc: object) -> None:
        if self.file is not None:
            with contextlib.suppress(OSError):  # a failed write was raised by its writer
                self.file.close()


def _targets_line(plan: SourcePlan, targets: list[int]) -> str:
    """Which targets a port's run estimates: its layout's, or any on sight."""
    if plan.meta is None:
        return ("targets: every target node heard (--layout FILE names the room's "
                "targets; any other is then ignored)")
    return (f"targets: {', '.join(map(str, targets))}, from --layout {plan.layout_file} "
            "(any other target is ignored and counted)")


def console_wanted(args: argparse.Namespace) -> bool:
    """Status lines redrawn in place: text output to a terminal, unless --lines."""
    return not (args.quiet or args.json or args.lines) and sys.stdout.isatty()


def _writers(args: argparse.Namespace, model: DistanceModel, labels: tuple[str, ...],
             csv_file: IO[str] | None) -> list[EstimateWriter]:
    edges = model.meta.bin_edges_m
    writers: list[EstimateWriter] = []
    if console_wanted(args):
        writers.append(ConsoleWriter(sys.stdout, edges, labels))
    elif not args.quiet:
        writers.append(JsonLinesWriter(sys.stdout, edges) if args.json
                       else TextWriter(sys.stdout, edges))
    if csv_file is not None:
        writers.append(CsvWriter(csv_file, edges, labels))
    return writers


def _loop(args: argparse.Namespace, model: DistanceModel, estimator: LiveEstimator,
          plan: SourcePlan, truth: CameraTruth | None, csv_file: IO[str] | None,
          heading: HeadingInput | None) -> int:
    # From here on a Ctrl-C stops the run at its next tick rather than wherever it lands
    # (host.runtime.interrupt): the outputs are closed and the summary printed.
    stop = threading.Event()
    with stop_requests(stop) as ctrl_c:
        run, sinks = _run_and_sum_up(args, model, estimator, plan, truth, csv_file, heading,
                                     stop, ctrl_c)
    live.linger(sinks, args.web_linger, not run.interrupted, note)  # the page: "ended"
    return 0


def _run_and_sum_up(args: argparse.Namespace, model: DistanceModel, estimator: LiveEstimator,
                    plan: SourcePlan, truth: CameraTruth | None, csv_file: IO[str] | None,
                    heading: HeadingInput | None, stop: threading.Event,
                    ctrl_c: threading.Event) -> tuple[SourceRun, list[Any]]:
    writers = _writers(args, model, estimator.node_labels, csv_file)
    try:
        sinks = live.open_outputs(args, model, plan.meta, truth, note)
    except BaseException:
        for w in writers:
            w.close()
        raise
    writers += sinks
    spread = TrackedSpread()
    node_wait = NodeWait(estimator, args.node_wait) if plan.is_port else None

    def on_tick(result: TickResult, columns: TruthColumns) -> None:
        if node_wait is not None:
            node_wait.check(result.t_s)
        if truth is not None and result.raw_distance_m is not None:
            for i in np.flatnonzero(result.target_ids == truth.target_id).tolist():
                spread.update(result, i, columns.truth_m)
        for w in writers:
            w.write(result, columns)

    console = next((w for w in writers if isinstance(w, ConsoleWriter)), None)

    def on_event(text: str) -> None:
        if console is None:
            note(text)
            return
        console.pause()  # the note goes where the status block was; the block below it
        note(text)
        console.resume()

    settle_heap()
    try:
        # Ticks are due on the source's clock: a port's own, a replay's recorded time.
        run = run_source(model, plan.source, estimator, truth, on_tick, on_event=on_event,
                         paced=plan.paced, speed=plan.speed, stop=stop)
        if ctrl_c.is_set():
            run = replace(run, interrupted=True)
    except OutputError:
        raise  # --out on a full disk: one line naming the file, the rows before it kept
    except (LinkError, OSError) as exc:
        live.linger(sinks, 0, False, note)  # the web server stops with us
        raise LinkError(f"source failed: {exc}") from None
    finally:
        unwritten = _close_all(writers)
    if unwritten is not None:  # the last rows did not reach the disk
        raise unwritten
    out = sys.stderr if args.json else sys.stdout
    tracked = (spread.summary(estimator.tracker is not None)
               if truth is not None and spread.raw.count else None)
    print_summary(run, model.meta.tick_s, estimator.ignored_readings, out, tracked,
                  estimator.ignored_target_ids)
    for sink in sinks:  # how the live outputs fared: notes, like their connection news
        note(sink.summary())
    s = run.stats
    extra = heading.summary() if heading else ""
    if s.headings or extra:
        note(f"heading: {s.headings} gyro HEADING frames ({s.unusable_headings} not used: "
             "uncalibrated or faulty)" + (f"; {extra}" if extra else ""))
    else:  # nothing to count: say so in words
        note("heading: no gyro HEADING frames (no board with a gyro sent one)")
    return run, sinks


def _close_all(writers: list[EstimateWriter]) -> OutputError | None:
    """Close every writer; the first new write failure (one already raised is not again)."""
    first = None
    for w in writers:
        try:
            w.close()
        except OutputError as exc:
            first = first or exc
    return first


def scratch_directory() -> tempfile.TemporaryDirectory[str]:
    """Where a --sim recording is written for the run (removed after it)."""
    return tempfile.TemporaryDirectory(prefix="infer-")


def target_groups(items: list[str], meta: SessionMeta | None) -> list[tuple[int, ...]]:
    """--target-group's groups ("0,5"), else the recording's (session.json
    extra.target_groups), else none."""
    if items:
        raw = []
        for item in items:
            try:
                raw.append([int(v) for v in item.split(",")])
            except ValueError:
                raise InputError(f"--target-group expects comma-separated node ids, got "
                                 f"{item!r}") from None
        return parse_target_groups(raw, "--target-group")
    if meta is not None and "target_groups" in meta.extra:
        return parse_target_groups(meta.extra["target_groups"], "session.json target_groups")
    return []
