"""How estimates leave host.infer: live text lines, JSON lines, or a CSV file.

One row per target per tick. Each row carries what a user needs to trust it:
the distance (the forward filter's estimate), its stated central interval
(interval_low_m / interval_high_m), the model's own unfiltered arg-max
(raw_distance_m), the probability of the chosen bin, the bin and its range, the
age of every node's latest reading, and the status (ok / degraded / none) with
the reason when it is not ok. When the source has ground truth, the truth
target's rows also carry the camera distance, the running MAE and, beside it,
the running MAE of the constant baseline over the same ticks.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from typing import IO

import numpy as np

from host.core.errors import WifiDistanceError
from host.runtime.tick_result import STATUS_NAMES, STATUS_OK, TickResult, has_estimate
from host.runtime.truth import RunningComparison


class TruthColumns:
    """Ground truth for one tick: which target it belongs to, its value, the running MAEs."""

    def __init__(self, target_id: int | None, truth_m: float,
                 error: RunningComparison) -> None:
        self.target_id = target_id
        self.truth_m = truth_m
        self.error = error

    def applies(self, target_id: int) -> bool:
        return self.target_id == target_id


NO_TRUTH = TruthColumns(None, math.nan, RunningComparison(None))


def _rounded(values: np.ndarray | None, nan: np.ndarray) -> list[float]:
    return np.round((nan if values is None else values).astype(np.float64), 4).tolist()


def _num(value: float, digits: int) -> float | None:
    return None if not math.isfinite(value) else round(float(value), digits)


class TickRows:
    """A TickResult's arrays as plain Python values, converted once per tick.

    Per-element numpy access costs about a microsecond each; with a thousand
    targets a tick that adds up to tens of milliseconds, so writers read these."""

    def __init__(self, result: TickResult, edges: np.ndarray) -> None:
        has = has_estimate(result.status)
        chosen = np.where(has, result.bin, 0)
        self.t_s = round(result.t_s, 3)
        self.target = result.target_ids.tolist()
        self.status = result.status.tolist()
        self.distance = np.round(result.distance_m.astype(np.float64), 4).tolist()
        self.confidence = np.round(result.confidence.astype(np.float64), 4).tolist()
        self.bin = result.bin.tolist()
        nan = np.full(len(result.target_ids), np.nan)
        self.raw = _rounded(result.raw_distance_m, nan)
        self.interval_low = _rounded(result.interval_lo_m, nan)
        self.interval_high = _rounded(result.interval_hi_m, nan)
        self.interval_level = round(float(result.interval_level), 4)
        self.low = np.round(edges[chosen], 4).tolist()
        self.high = np.round(edges[chosen + 1], 4).tolist()
        self._ages = np.round(result.ages_s.astype(np.float64), 3)
        self.ages = self._ages.tolist()
        self.labels = result.node_labels
        self.reasons = result.reasons

    def __len__(self) -> int:
        return len(self.target)

    def age_columns(self) -> list[list[float]]:
        """The ages node by node (one list per column of node_labels)."""
        return self._ages.T.tolist()

    def as_dict(self, row: int, truth: TruthColumns) -> dict[str, object]:
        target = self.target[row]
        has = bool(has_estimate(self.status[row]))
        mine = truth.applies(target)
        return {
            "t_s": self.t_s,
            "target": target,
            "status": STATUS_NAMES[self.status[row]],
            "distance_m": self.distance[row] if has else None,
            "confidence": self.confidence[row] if has else None,
            "bin": self.bin[row] if has else None,
            "bin_low_m": self.low[row] if has else None,
            "bin_high_m": self.high[row] if has else None,
            "interval_low_m": _finite(self.interval_low[row]) if has else None,
            "interval_high_m": _finite(self.interval_high[row]) if has else None,
            "interval_level": self.interval_level if has else None,
            "raw_distance_m": _finite(self.raw[row]) if has else None,
            "ages_s": {(str(target) if label == "target" else label): _finite(a)
                       for label, a in zip(self.labels, self.ages[row], strict=True)},
            "reason": self.reasons.get(row),
            "truth_m": _num(truth.truth_m, 4) if mine else None,
            "running_mae_m": _num(truth.error.model.mae_m, 4) if mine else None,
            "running_constant_mae_m": _num(truth.error.constant.mae_m, 4) if mine else None,
        }


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


class OutputError(WifiDistanceError, OSError):
    """An estimates file that cannot be written (one line naming it)."""


class EstimateWriter:
    """Base: turns a TickResult into rows; subclasses say how a row is written."""

    def __init__(self, stream: IO[str], bin_edges_m: list[float]) -> None:
        self.stream = stream
        self.edges = np.asarray(bin_edges_m, dtype=np.float64)
        self.failed = False

    def write(self, result: TickResult, truth: TruthColumns = NO_TRUTH) -> None:
        rows = TickRows(result, self.edges)
        text = "".join(self.format_row(rows, row, truth) for row in range(len(rows)))
        self._io(lambda: (self.stream.write(text), self.stream.flush()))

    def format_row(self, rows: TickRows, row: int, truth: TruthColumns) -> str:
        raise NotImplementedError

    def close(self) -> None:
        self._io(self.stream.flush)

    def _io(self, action: Callable[[], object]) -> None:
        """A failed write (a full disk) is an OutputError naming the file; after one, the
        writer writes nothing more (the rows before it were flushed tick by tick)."""
        if self.failed:
            return
        try:
            action()
        except OSError as exc:
            self.failed = True
            name = getattr(self.stream, "name", "output")
            raise OutputError(f"{name}: cannot write the estimates "
                              f"({exc.strerror or exc})") from None


class TextWriter(EstimateWriter):
    """A line a person can read as it scrolls by."""

    def format_row(self, rows: TickRows, row: int, truth: TruthColumns) -> str:
        target = rows.target[row]
        ages = " ".join(
            f"{label if label != 'target' else target}:{_age_text(a)}"
            for label, a in zip(rows.labels, rows.ages[row], strict=True))
        head = f"{rows.t_s:8.2f} s  target {target}"
        if not has_estimate(rows.status[row]):
            return f"{head}  no estimate: {rows.reasons.get(row, '')}  | age {ages} s\n"
        text = f"{head}  {rows.distance[row]:5.2f} m  "
        if math.isfinite(rows.interval_low[row]):
            text += f"[{rows.interval_low[row]:.2f}, {rows.interval_high[row]:.2f}] m  "
        text += (f"p={rows.confidence[row]:.2f}  "
                 f"bin {rows.bin[row]:2d} [{rows.low[row]:.2f}, {rows.high[row]:.2f}) m  "
                 f"| age {ages} s")
        if truth.applies(target) and math.isfinite(truth.truth_m):
            text += f"  | truth {truth.truth_m:.2f} m"
        if truth.applies(target) and truth.error.count:
            text += f"  MAE {_mae_text(truth.error)}"
        if row in rows.reasons:
            text += f"  | DEGRADED: {rows.reasons[row].removeprefix('degraded: ')}"
        return text + "\n"


def _mae_text(error: RunningComparison) -> str:
    """'26.6 cm, constant 41.0 cm (1779)': the model's running MAE never stands alone."""
    constant = (f"{error.constant.mae_m * 100:.1f} cm" if error.constant.count else "n/a")
    return f"{error.model.mae_m * 100:.1f} cm, constant {constant} ({error.count})"


def _age_text(age: float) -> str:
    return "never" if not math.isfinite(age) else f"{age:.2f}"


class JsonLinesWriter(EstimateWriter):
    """One JSON object per target per tick (keys: see `TickRows.as_dict`).

    Formatted by hand rather than by json.dumps of a dict: at a thousand targets
    per tick this is the difference between fitting in the 50 ms tick and not.
    The fields and their order are exactly those of `TickRows.as_dict`. Plain rows
    (ok, no ground truth, every number finite), nearly all of them in a big
    deployment, are filled into one template per tick; the rest take `format_row`.
    """

    def write(self, result: TickResult, truth: TruthColumns = NO_TRUTH) -> None:
        rows = TickRows(result, self.edges)
        lines = self._plain_lines(rows)
        for row in self._special_rows(rows, result, truth):
            lines[row] = self.format_row(rows, row, truth)
        self.stream.write("".join(lines))
        self.stream.flush()

    @staticmethod
    def _special_rows(rows: TickRows, result: TickResult, truth: TruthColumns) -> list[int]:
        """Rows the template cannot write: not ok, a reason, a NaN, or the truth target."""
        special = result.status != STATUS_OK
        special |= ~np.isfinite(result.ages_s).all(axis=1)
        special |= ~(np.isfinite(result.distance_m) & np.isfinite(result.confidence))
        for extra in (result.raw_distance_m, result.interval_lo_m, result.interval_hi_m):
            special |= np.ones(len(special), bool) if extra is None else ~np.isfinite(extra)
        if truth.target_id is not None:
            special |= result.target_ids == truth.target_id
        return sorted({*np.flatnonzero(special).tolist(), *rows.reasons})

    @staticmethod
    def _plain_lines(rows: TickRows) -> list[str]:
        """Every row as if it were plain; `write` replaces the ones that are not."""
        if not len(rows):
            return []
        # One %-template per tick: the tick's time and the node labels are fixed in it.
        age_keys = ["%d" if label == "target" else label.replace("%", "%%")
                    for label in rows.labels]
        ages = ", ".join(f'"{key}": %r' for key in age_keys)
        template = ('{"t_s": ' + repr(rows.t_s) + ', "target": %d, "status": "ok", '
                    '"distance_m": %r, "confidence": %r, "bin": %d, "bin_low_m": %r, '
                    '"bin_high_m": %r, "interval_low_m": %r, "interval_high_m": %r, '
                    '"interval_level": ' + repr(rows.interval_level) + ', '
                    '"raw_distance_m": %r, "ages_s": {' + ages + '}, "reason": null, '
                    '"truth_m": null, "running_mae_m": null, '
                    '"running_constant_mae_m": null}\n')
        columns: list[list] = [rows.target, rows.distance, rows.confidence, rows.bin,
                               rows.low, rows.high, rows.interval_low, rows.interval_high,
                               rows.raw]
        for key, ages_of_node in zip(age_keys, rows.age_columns(), strict=True):
            if key == "%d":  # the target's own id is its age key: filled in twice
                columns.append(rows.target)
            columns.append(ages_of_node)
        return list(map(template.__mod__, zip(*columns, strict=True)))

    def format_row(self, rows: TickRows, row: int, truth: TruthColumns) -> str:
        target = rows.target[row]
        ages = ", ".join(f'"{target if label == "target" else label}": {_json_num(a)}'
                         for label, a in zip(rows.labels, rows.ages[row], strict=True))
        status = rows.status[row]
        reason = rows.reasons.get(row)
        if not has_estimate(status):
            estimate = ('"distance_m": null, "confidence": null, "bin": null, '
                        '"bin_low_m": null, "bin_high_m": null, "interval_low_m": null, '
                        '"interval_high_m": null, "interval_level": null, '
                        '"raw_distance_m": null')
        else:
            estimate = (f'"distance_m": {_json_num(rows.distance[row])}, '
                        f'"confidence": {_json_num(rows.confidence[row])}, '
                        f'"bin": {rows.bin[row]}, "bin_low_m": {rows.low[row]!r}, '
                        f'"bin_high_m": {rows.high[row]!r}, '
                        f'"interval_low_m": {_json_num(rows.interval_low[row])}, '
                        f'"interval_high_m": {_json_num(rows.interval_high[row])}, '
                        f'"interval_level": {rows.interval_level!r}, '
                        f'"raw_distance_m": {_json_num(rows.raw[row])}')
        mine = truth.applies(target)
        truth_m = _json_num(_num(truth.truth_m, 4) if mine else None)
        mae = _json_num(_num(truth.error.model.mae_m, 4) if mine else None)
        constant = _json_num(_num(truth.error.constant.mae_m, 4) if mine else None)
        return (f'{{"t_s": {rows.t_s!r}, "target": {target}, "status": '
                f'"{STATUS_NAMES[status]}", {estimate}, "ages_s": {{{ages}}}, '
                f'"reason": {json.dumps(reason)}, "truth_m": {truth_m}, '
                f'"running_mae_m": {mae}, "running_constant_mae_m": {constant}}}\n')


def _json_num(value: float | None) -> str:
    return "null" if value is None or not math.isfinite(value) else repr(value)


class CsvWriter(EstimateWriter):
    """The same fields as the JSON lines, node ages as age_target, age_<ref id>..."""

    def __init__(self, stream: IO[str], bin_edges_m: list[float],
                 node_labels: tuple[str, ...]) -> None:
        super().__init__(stream, bin_edges_m)
        self.node_labels = node_labels
        self._csv = csv.writer(stream, lineterminator="\n")
        self._csv.writerow(["t_s", "target", "status", "distance_m", "confidence", "bin",
                            *(f"age_{label}" for label in node_labels), "truth_m",
                            "running_mae_m", "running_constant_mae_m", "reason",
                            "interval_low_m", "interval_high_m", "raw_distance_m"])

    def write(self, result: TickResult, truth: TruthColumns = NO_TRUTH) -> None:
        self._io(lambda: self._write_rows(result, truth))

    def _write_rows(self, result: TickResult, truth: TruthColumns) -> None:
        rows = TickRows(result, self.edges)
        for row in range(len(rows)):
            d = rows.as_dict(row, truth)
            ages_s = d["ages_s"]
            assert isinstance(ages_s, dict)  # TickRows.as_dict: node label -> age
            ages = list(ages_s.values())
            self._csv.writerow([d["t_s"], d["target"], d["status"], _cell(d["distance_m"]),
                                _cell(d["confidence"]), _cell(d["bin"]),
                                *(_cell(a) for a in ages), _cell(d["truth_m"]),
                                _cell(d["running_mae_m"]), _cell(d["running_constant_mae_m"]),
                                _cell(d["reason"]), _cell(d["interval_low_m"]),
                                _cell(d["interval_high_m"]), _cell(d["raw_distance_m"])])
        self.stream.flush()


def _cell(value: object) -> object:
    return "" if value is None else value
