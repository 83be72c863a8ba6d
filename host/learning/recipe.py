"""Training a configuration end to end, as host.train and host.release both do: the
sessions read and prepared, the protocol's folds trained and calibrated, the run
directory written. One function, so the two cannot drift apart."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from host.core.session import SessionError
from host.learning.checkpoint import save_run
from host.learning.config import TrainConfig
from host.learning.dataset import SessionSeries, WindowSet, make_windows
from host.learning.preparation import heading_summary, load_series, model_series
from host.learning.protocol import run_protocol, summarise
from host.learning.results import ProtocolResult
from host.learning.training import set_determinism

# Told which sessions gave windows (None: none did) before training starts; it may
# refuse them by raising (host.train refuses mixed tick intervals so).
SessionReport = Callable[[list[SessionSeries], WindowSet | None], None]


@dataclass
class TrainedRun:
    """What `train_recipe` wrote to its run directory, in memory."""

    series: list[SessionSeries]
    result: ProtocolResult
    metrics: dict[str, Any]


def train_recipe(data: Path | str, cfg: TrainConfig, out: Path, *, progress: bool = True,
                 plots: bool = True, report: SessionReport | None = None,
                 resume: dict[str, Any] | None = None,
                 catch_interrupt: bool = False,
                 series: list[SessionSeries] | None = None, jobs: int = 1) -> TrainedRun:
    """Train `cfg` on the sessions in `data` and save the run to `out`. `series`: the
    sessions already read and filtered with cfg.kernel (the default recipe reads them
    first for their tick), so that nothing is read or median-filtered twice.

    `resume` and `catch_interrupt` are run_protocol's (Ctrl-C raises
    TrainingInterrupted, with what it takes to continue; nothing is saved here then), and
    so is `jobs` (a gradient model's folds fitted that many at a time)."""
    set_determinism(cfg.seed, cfg.threads)
    started = time.monotonic()
    series = load_series(data, cfg) if series is None else series
    try:
        prepared = model_series(series, cfg)
        windows = make_windows(prepared, cfg.window)
    except SessionError:
        if report is not None:
            report(series, None)  # why each one gave nothing
        raise
    if report is not None:
        report(series, windows)
    prepared_at = time.monotonic()
    result = run_protocol(windows, cfg, progress, resume=resume,
                          catch_interrupt=catch_interrupt, jobs=jobs)
    fitted_at = time.monotonic()
    metrics = {**summarise(result, cfg.seed, jobs), "heading": heading_summary(prepared, cfg)}
    summarised_at = time.monotonic()
    save_run(out, result, series, metrics, plots=plots)
    # each stage's wall time beside run_protocol's fit and calibrate (host.release's card)
    result.timings = {"windows_s": prepared_at - started, **result.timings,
                      "summary_s": summarised_at - fitted_at,
                      "save_s": time.monotonic() - summarised_at}
    return TrainedRun(series, result, metrics)
