"""The windows a configuration trains on: the sessions read, their distance filtered,
and the series prepared as the model sees them."""

from __future__ import annotations

from pathlib import Path

from host.learning.config import TrainConfig
from host.learning.dataset import (
    SessionSeries,
    WindowSet,
    centred_on_running_mean,
    held_at_row_interval,
    load_sessions,
    make_windows,
    prepare_session,
    relative_to_references,
    without_reference_moves,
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
    k-th interval, cyclically), then relative to each link's own running mean or to the
    references' level, then without the references' moves, each when cfg asks."""
    intervals = cfg.hold_row_intervals_s
    if intervals:
        series = [held_at_row_interval(s, float(intervals[k % len(intervals)]))
                  for k, s in enumerate(series)]
    if cfg.running_centre:
        series = [centred_on_running_mean(s) for s in series]
    elif cfg.reference_settle_s > 0:
        series = [relative_to_references(s, cfg.reference_settle_s) for s in series]
    if cfg.zero_references:
        series = [without_reference_moves(s) for s in series]
    return series
