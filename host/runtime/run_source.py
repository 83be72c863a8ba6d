"""A model run over a whole source, as a library call that returns what happened.

`run_source` drives a TickLoop over an opened source (fast, or paced on the source's
clock), keeps the running comparison against the camera (the model beside the
constant baseline over the same ticks) and hands every tick to an optional callback
with its truth columns: host.infer writes its lines from there. `replay_recording`
plays a recorded session back as fast as it can and returns the scored estimates:
the release pipeline (`make model`) scores held-out layouts and the demo with it.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from host.core.defaults import HEADING_MAX_AGE_S, MAX_AGE_S, STALE_AFTER_S
from host.core.errors import InputError
from host.core.session import META_FILE, SessionMeta, read_meta
from host.link.heading_input import SOURCE_CAMERA, HeadingSource
from host.link.replay import ReplaySource
from host.link.source import Source
from host.runtime.estimator import (
    LiveEstimator,
    TickResult,
)
from host.runtime.heading_sources import open_heading_input
from host.runtime.onnx_model import DistanceModel
from host.runtime.output import NO_TRUTH, TruthColumns
from host.runtime.runner import RunStats, TickLoop
from host.runtime.truth import CameraTruth, RunningComparison

TickCallback = Callable[[TickResult, TruthColumns], None]


@dataclass
class ScoredEstimates:
    """The truth target's estimates that had a camera truth, in tick order."""

    t_s: list[float] = field(default_factory=list)
    distance_m: list[float] = field(default_factory=list)
    truth_m: list[float] = field(default_factory=list)
    bin: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.t_s)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(estimate m, truth m, bin) as numpy arrays."""
        return (np.asarray(self.distance_m, np.float64), np.asarray(self.truth_m, np.float64),
                np.asarray(self.bin, np.int64))


@dataclass
class SourceRun:
    """What a run over a source returns."""

    stats: RunStats
    frames: int
    crc_failures: int
    model_calls: int
    comparison: RunningComparison  # model and constant MAE over the same ticks
    has_truth: bool
    interrupted: bool  # Ctrl-C ended it
    scored: ScoredEstimates | None  # with keep_scored only


def run_source(model: DistanceModel, source: Source, estimator: LiveEstimator,
               truth: CameraTruth | None = None, on_tick: TickCallback | None = None,
               on_event: Callable[[str], None] = lambda _: None, paced: bool = False,
               speed: float = 1.0, keep_scored: bool = False,
               stop: threading.Event | None = None) -> SourceRun:
    """Run `estimator` over every item of the (opened) `source` until it ends, `stop` is
    set or Ctrl-C. Paced: ticks fall due in (scaled) real time on the source's clock.
    `keep_scored` keeps every scored estimate (a replay; unbounded on a live port)."""
    error = RunningComparison(model.meta.constant_prediction_m)
    scored = ScoredEstimates() if keep_scored else None

    def tick(result: TickResult) -> None:
        columns = NO_TRUTH
        if truth is not None:
            columns = TruthColumns(truth.target_id, truth.at(result.t_s), error)
            for i in np.flatnonzero(result.target_ids == truth.target_id).tolist():
                estimate = float(result.distance_m[i])
                error.update(estimate, columns.truth_m)
                if scored is not None and math.isfinite(estimate) \
                        and math.isfinite(columns.truth_m):
                    scored.t_s.append(result.t_s)
                    scored.distance_m.append(estimate)
                    scored.truth_m.append(columns.truth_m)
                    scored.bin.append(int(result.bin[i]))
        if on_tick is not None:
            on_tick(result, columns)

    loop = TickLoop(estimator, tick, on_event=on_event)
    stop = stop or threading.Event()
    interrupted = False
    try:
        if paced:
            loop.run_paced(source.items, stop, start_t_s=source.clock(), speed=speed)
        else:
            loop.run_fast(source.items(stop))
    except KeyboardInterrupt:
        interrupted = True
        stop.set()
    frames, crc_failures = loop.frame_counts()
    return SourceRun(loop.stats, frames, crc_failures, model.calls, error, truth is not None,
                     interrupted, scored)


def recording_meta(recording: Path) -> tuple[Path, SessionMeta | None]:
    """The session directory of a recording (a directory or its raw.bin) and its
    session.json, if it has one."""
    directory = recording if recording.is_dir() else recording.parent
    meta = read_meta(directory) if (directory / META_FILE).is_file() else None
    return directory, meta


def replay_recording(model: DistanceModel, recording: Path,
                     stale_after_s: float = STALE_AFTER_S,
                     max_age_s: float = MAX_AGE_S) -> SourceRun:
    """Replay a recorded session (its raw.bin) as fast as it goes, scored against its
    camera; every target in its session.json is estimated. A model trained on
    heading-corrected input gets the session's camera headings, as live it would get
    a heading source."""
    directory, meta = recording_meta(recording)
    targets = (list(meta.target_ids) if meta is not None
               else [model.meta.node_ids[model.meta.target_column]])
    estimator = LiveEstimator(model, stale_after_s, max_age_s, targets,
                              headings=_camera_heading(model, directory, meta))
    truth = (CameraTruth.from_session(directory, meta, model.meta.tick_s)
             if meta is not None else None)
    source = ReplaySource(recording, speed=math.inf)
    source.open()
    try:
        return run_source(model, source, estimator, truth, keep_scored=True)
    finally:
        source.close()


def _camera_heading(model: DistanceModel, directory: Path,
                    meta: SessionMeta | None) -> list[HeadingSource]:
    """For a model trained on heading-corrected input, the recording's camera headings
    (as `host.infer --heading-from camera` gives them), where it has any."""
    if not model.meta.heading_corrected or meta is None:
        return []
    try:
        return [open_heading_input(SOURCE_CAMERA, lambda: 0.0, HEADING_MAX_AGE_S,
                                   lambda: None, "", lambda _: None,
                                   session=(directory, meta)).source]
    except InputError:  # no camera.csv, or none with a heading: read uncorrected
        return []
