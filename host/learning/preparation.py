"""The windows a configuration trains on: the sessions read, their distance filtered,
and the series prepared as the model sees them."""

from __future__ import annotations

from pathlib import Path

from host.learning.config import TrainConfig
from host.learning.dataset import (
    SessionSeries,
    WindowSet,
    held_at_row_interval,
    load_sessions,
    make_windows,
    prepare_session,
    with_model_input,
)


def load_series(data: Path | str, cfg: TrainConfig) -> list[SessionSeries]:
    """The sessions in `data` (a session, a directory of them, an authors' CSV), each
    with its camera distance filtered by cfg.kernel."""
    return [prepare_session(s, cfg.kernel) for s in load_sessions(data)]


def load_windows(data: Path | str, cfg: TrainConfig) -> tuple[list[SessionSeries], WindowSet]:
    """The sessions in `data` and the windows cfg trains on."""
    series = load_series(data, cfg)
    return series, make_windows(model_series(series, cfg), cfg.window)


def model_series(series: list[SessionSeries], cfg: TrainConfig) -> list[SessionSeries]:
    """The series as the model sees them: held at their row intervals (session k at the
    k-th interval, cyclically), then made into the network's input as cfg.model_input
    says (host.estimation.model_input, the code the runtime runs too)."""
    intervals = cfg.hold_row_intervals_s
    if intervals:
        series = [held_at_row_interval(s, float(intervals[k % len(intervals)]))
                  for k, s in enumerate(series)]
    return [with_model_input(s, cfg.model_input) for s in series]
