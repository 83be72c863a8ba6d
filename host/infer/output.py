"""How estimates leave host.infer: live text lines, JSON lines, or a CSV file.

One row per target per tick. Each row carries what a user needs to trust it:
the distance, the probability of the chosen bin, the bin and its range, the
age of every node's latest reading, and the status (ok / degraded / none) with
the reason when it is not ok. When the source has ground truth, the truth
target's rows also carry the camera distance and the running MAE.
"""

from __future__ import annotations

import csv
import json
import math
from typing import IO

import numpy as np

from host.infer.estimator import STATUS_NAMES, STATUS_NONE, TickResult
from host.infer.truth import RunningError


class TruthColumns:
    """Ground truth for one tick: which target it belongs to, its value, the running MAE."""

    def __init__(self, target_id: int | None, truth_m: float, error: RunningError) -> None:
        self.target_id = target_id
        self.truth_m = truth_m
        self.error = error

    def applies(self, target_id: int) -> bool:
        return self.target_id == target_id


NO_TRUTH = TruthColumns(None, math.nan, RunningError())


def _num(value: float, digits: int) -> float | None:
    return None if not math.isfinite(value) else round(float(value), digits)


class EstimateWriter:
    """Base: turns a TickResult into rows; subclasses say how a row is written."""

    def __init__(self, stream: IO[str], bin_edges_m: list[float]) -> None:
        self.stream = stream
        self.edges = np.asarray(bin_edges_m, dtype=np.float64)

    def write(self, result: TickResult, truth: TruthColumns = NO_TRUTH) -> None:
        for row in range(len(result)):
            self.write_row(result, row, truth)
        self.stream.flush()

    def write_row(self, result: TickResult, row: int, truth: TruthColumns) -> None:
        raise NotImplementedError

    def close(self) -> None:
        self.stream.flush()


class TextWriter(EstimateWriter):
    """A line a person can read as it scrolls by."""

    def write_row(self, result: TickResult, row: int, truth: TruthColumns) -> None:
        target = int(result.target_ids[row])
        ages = " ".join(
            f"{label if label != 'target' else target}:{_age_text(a)}"
            for label, a in zip(result.node_labels, result.ages_s[row], strict=True))
        head = f"{result.t_s:8.2f} s  target {target}"
        status = int(result.status[row])
        if status == STATUS_NONE:
            self.stream.write(f"{head}  no estimate: {result.reasons.get(row, '')}"
                              f"  | age {ages} s\n")
            return
        b = int(result.bin[row])
        text = (f"{head}  {result.distance_m[row]:5.2f} m  p={result.confidence[row]:.2f}  "
                f"bin {b:2d} [{self.edges[b]:.2f}, {self.edges[b + 1]:.2f}) m  | age {ages} s")
        if truth.applies(target) and math.isfinite(truth.truth_m):
            text += f"  | truth {truth.truth_m:.2f} m"
        if truth.applies(target) and truth.error.count:
            text += f"  MAE {truth.error.mae_m * 100:.1f} cm ({truth.error.count})"
        if row in result.reasons:
            text += f"  | DEGRADED: {result.reasons[row].removeprefix('degraded: ')}"
        self.stream.write(text + "\n")


def _age_text(age: float) -> str:
    return "never" if not math.isfinite(age) else f"{age:.2f}"


def _row_dict(result: TickResult, row: int, truth: TruthColumns, edges: np.ndarray
              ) -> dict[str, object]:
    target = int(result.target_ids[row])
    status = int(result.status[row])
    b = int(result.bin[row])
    has = status != STATUS_NONE
    mine = truth.applies(target)
    return {
        "t_s": round(result.t_s, 3),
        "target": target,
        "status": STATUS_NAMES[status],
        "distance_m": _num(result.distance_m[row], 4) if has else None,
        "confidence": _num(result.confidence[row], 4) if has else None,
        "bin": b if has else None,
        "bin_low_m": round(float(edges[b]), 4) if has else None,
        "bin_high_m": round(float(edges[b + 1]), 4) if has else None,
        "ages_s": {(str(target) if label == "target" else label): _num(a, 3)
                   for label, a in zip(result.node_labels, result.ages_s[row], strict=True)},
        "reason": result.reasons.get(row),
        "truth_m": _num(truth.truth_m, 4) if mine else None,
        "running_mae_m": _num(truth.error.mae_m, 4) if mine else None,
    }


class JsonLinesWriter(EstimateWriter):
    """One JSON object per target per tick (keys: see `_row_dict`)."""

    def write_row(self, result: TickResult, row: int, truth: TruthColumns) -> None:
        self.stream.write(json.dumps(_row_dict(result, row, truth, self.edges)) + "\n")


class CsvWriter(EstimateWriter):
    """The same fields as the JSON lines, node ages as age_target, age_<ref id>..."""

    def __init__(self, stream: IO[str], bin_edges_m: list[float],
                 node_labels: tuple[str, ...]) -> None:
        super().__init__(stream, bin_edges_m)
        self.node_labels = node_labels
        self._csv = csv.writer(stream, lineterminator="\n")
        self._csv.writerow(["t_s", "target", "status", "distance_m", "confidence", "bin",
                            *(f"age_{label}" for label in node_labels), "truth_m",
                            "running_mae_m", "reason"])

    def write_row(self, result: TickResult, row: int, truth: TruthColumns) -> None:
        d = _row_dict(result, row, truth, self.edges)
        ages = list(d["ages_s"].values())  # type: ignore[union-attr]

        def cell(v: object) -> object:
            return "" if v is None else v

        self._csv.writerow([d["t_s"], d["target"], d["status"], cell(d["distance_m"]),
                            cell(d["confidence"]), cell(d["bin"]), *(cell(a) for a in ages),
                            cell(d["truth_m"]), cell(d["running_mae_m"]), cell(d["reason"])])
