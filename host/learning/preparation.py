"""The windows a configuration trains on: the sessions read, their distance filtered,
and the series prepared as the model sees them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from host.learning.config import TrainConfig
from host.learning.dataset import (
    SessionSeries,
    WindowSet,
    held_at_row_interval,
    load_sessions,
    make_windows,
    prepare_session,
    with_heading,
    with_model_input,
)
from host.learning.heading import resolve_use_heading


def load_series(data: Path | str, cfg: TrainConfig) -> list[SessionSeries]:
    """The sessions in `data` (a session, a directory of them, an authors' CSV), each
    with its camera distance filtered by cfg.kernel (and its camera heading, unless
    cfg.use_heading is "off": camera.csv is then not read)."""
    return [prepare_session(s, cfg.kernel, heading=cfg.use_heading != "off")
            for s in load_sessions(data)]


def load_windows(data: Path | str, cfg: TrainConfig) -> tuple[list[SessionSeries], WindowSet]:
    """The sessions in `data` and the windows cfg trains on."""
    series = load_series(data, cfg)
    return series, make_windows(model_series(series, cfg), cfg.window)


def uses_heading(series: list[SessionSeries], cfg: TrainConfig) -> bool:
    """Whether cfg corrects the target for heading on these sessions (cfg.use_heading:
    "auto" is on when every session has a camera heading)."""
    return resolve_use_heading(cfg.use_heading, [s.name for s in series],
                               [s.heading_deg is not None for s in series])


def model_series(series: list[SessionSeries], cfg: TrainConfig) -> list[SessionSeries]:
    """The series as the model sees them: held at their row intervals (session k at the
    k-th interval, cyclically), the target corrected for heading where it is used
    (host.learning.heading), then made into the network's input as cfg.model_input says
    (host.estimation.model_input, the code the runtime runs too): the live order."""
    intervals = cfg.hold_row_intervals_s
    if intervals:
        series = [held_at_row_interval(s, float(intervals[k % len(intervals)]))
                  for k, s in enumerate(series)]
    if uses_heading(series, cfg):
        series = [with_heading(s) for s in series]
    return [with_model_input(s, cfg.model_input) for s in series]


def heading_summary(series: list[SessionSeries], cfg: TrainConfig) -> dict[str, Any]:
    """What a run says about the heading: the setting, whether it was used, and each
    session's pattern fitted with its camera labels (model_series' output)."""
    patterns = {s.name: {"peak_to_peak_db": round(s.pattern.pattern.peak_to_peak_db(), 2),
                         "std_db": round(s.pattern.pattern.std_db(), 2),
                         "r2": round(s.pattern.r2, 3),
                         "path_loss_exponent": round(s.pattern.exponent, 3)}
                for s in series if s.pattern is not None}
    return {"setting": cfg.use_heading, "used": bool(patterns),
            "sessions_with_heading": sum(s.heading_deg is not None for s in series),
            "sessions": len(series), "patterns": patterns}
