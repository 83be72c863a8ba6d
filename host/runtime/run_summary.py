"""What host.infer says about a run: the model's own held-out figures beside the
constant's, the run summed up at the end (ticks, estimates, readings, tick time), and
against the camera the running MAE beside the constant's on the same ticks, the
unfiltered arg-max's, the estimates' spread beside the truth's and the interval's hits."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import IO

import numpy as np

from host.runtime.onnx_model import DistanceModel
from host.runtime.run_source import SourceRun
from host.runtime.tick_result import TickResult
from host.runtime.truth import RunningComparison, RunningError


def honest_metrics(model: DistanceModel) -> str:
    """The model's held-out MAE with its protocol, next to the constant baseline's."""
    def mae(metrics: object) -> str:
        value = metrics.get("mae_cm", {}) if isinstance(metrics, dict) else None
        value = value.get("value") if isinstance(value, dict) else value
        return f"{value:.1f} cm" if isinstance(value, (int, float)) else "n/a"

    m = model.meta.metrics
    return (f"{model.meta.protocol} MAE {mae(m)}, constant baseline "
            f"{mae(m.get('constant_baseline'))}")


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

    def update(self, result: TickResult, row: int, truth_m: float) -> None:
        estimate = float(result.distance_m[row])
        raw = result.raw_distance_m
        if raw is None or not (math.isfinite(estimate) and math.isfinite(truth_m)):
            return
        self.raw.update(float(raw[row]), truth_m)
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


def print_summary(run: SourceRun, tick_s: float, ignored: int, out: IO[str],
                  tracked: str | None = None, stray_targets: Iterable[int] = ()) -> None:
    """The run summed up, on stdout (stderr when stdout carries JSON lines);
    `stray_targets`: the target ids heard that the layout does not list."""
    def _note(text: str) -> None:
        print(f"# {text}", file=out, flush=True)

    s = run.stats
    ending = "interrupted" if run.interrupted else "end of source"
    _note(f"{ending}: {s.ticks} ticks, {s.estimates} estimates ({s.degraded} degraded), "
          f"{s.no_estimate} without estimate, {s.implausible} implausible; {s.readings} readings "
          f"({s.invalid_readings} invalid: flagged or outside the chip's range, "
          f"{s.implausible_readings} of them flagged valid; "
          f"{ignored} from nodes not in the layout, ignored{_strays(stray_targets)}), "
          f"{run.frames} frames, "
          f"{run.crc_failures} CRC failures; {run.model_calls} onnxruntime calls")
    if run.has_truth:
        _note(truth_line(run.comparison))
    if tracked is not None:  # the filter against the camera: unfiltered MAE, spreads
        _note(tracked)
    _note(f"tick time p50 {s.tick_percentile_ms(50):.2f} ms, p99 "
          f"{s.tick_percentile_ms(99):.2f} ms (model + outputs); {s.late_ticks} late ticks "
          f"(done more than one {tick_s * 1e3:.0f} ms tick after due)")


def _strays(ids: Iterable[int]) -> str:
    """`: targets 9, 12` for the summary's ignored count (nothing when none)."""
    listed = sorted(ids)
    if not listed:
        return ""
    shown = ", ".join(map(str, listed[:8])) + (f" and {len(listed) - 8} more"
                                               if len(listed) > 8 else "")
    return f" (target{'s' if len(listed) > 1 else ''} {shown} among them)"


def truth_line(error: RunningComparison) -> str:
    """The running MAE against the camera beside the constant's on the same ticks."""
    if not error.count:
        return "running MAE against the camera: n/a"
    constant = (f"{error.constant.mae_m * 100:.1f} cm (it always says "
                f"{error.constant_m:.2f} m)" if error.constant.count and error.constant_m
                else "n/a (not in this model's metadata)")
    return (f"running MAE against the camera: {error.model.mae_m * 100:.1f} cm over "
            f"{error.count} estimates; constant baseline over the same ticks: {constant}")
