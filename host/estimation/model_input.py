"""What the network's input is made of: one specification (`ModelInput`, stored in a
model's metadata) and the only code that orders, centres, levels and zeroes its columns,
in a batch form (training, host.learning.dataset; the held replay,
host.runtime.held_replay) and a streaming form (the live estimator,
host.runtime.estimator) that give the network the same arrays, bit for bit.

- Columns in the model's order (`column_order`).
- Rows held at a period: a recording or coordinator slower than the tick gives, at every
  tick, the latest row at or before it (`in_force`, `tick_rows`).
- Each link relative to its own running mean since it was first heard (`running_centre`).
- Every link relative to the references' level (`reference_settle_s`): the running mean
  of the references' mean from the first tick at which all of them are heard, frozen
  once `reference_settle_s` has passed. A window gets the level in force at its last
  tick, so that live and offline read no later reading than the window's own.
- Reference columns the network must not read, entered as 0 (`zero_references`), last:
  a zeroed column is 0 whatever the level.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from host.core.errors import InputError, one_line
from host.estimation.references import ReferenceLevel

# Times within this of a row's time count as at it (float sums of ticks are not exact).
TIME_EPSILON_S = 1e-9


def in_force(row_t_s: np.ndarray, at_t_s: np.ndarray) -> np.ndarray:
    """Index of the latest row at or before each time (-1 before the first row)."""
    return np.searchsorted(row_t_s, np.asarray(at_t_s) + TIME_EPSILON_S, side="right") - 1


def tick_rows(t_s: np.ndarray, tick_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Times every tick_s from the first row on, and the index of the row in force at each."""
    t_s = np.asarray(t_s, dtype=np.float64)
    if len(t_s) == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    n = int(np.floor((t_s[-1] - t_s[0]) / tick_s + TIME_EPSILON_S)) + 1
    ticks = t_s[0] + np.arange(n) * tick_s
    return ticks, in_force(t_s, ticks).astype(np.int64)


def running_mean(values: np.ndarray) -> np.ndarray:
    """Each column's mean over its rows so far, from its first finite value on (causal:
    row i sees rows up to i only); NaN before a column's first value. NaN rows after
    that are skipped (the mean holds)."""
    x = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(x)
    total = np.cumsum(np.where(finite, x, 0.0), axis=0)
    count = np.cumsum(finite, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def column_order(have: Sequence[int], want: Sequence[int]) -> list[int]:
    """The positions in `have` (node ids) of the model's columns `want`, in its order."""
    index = {int(n): j for j, n in enumerate(have)}
    missing = [int(n) for n in want if int(n) not in index]
    if missing:
        raise InputError(f"no column for node(s) {missing} the model reads (have: "
                         f"{[int(n) for n in have]})")
    return [index[int(n)] for n in want]


@dataclass(frozen=True)
class ModelInput:
    """How a model's input columns are made from its nodes' RSSI (dBm); a model's
    metadata and a training configuration carry the same three fields."""

    reference_settle_s: float = 0.0  # > 0: every link minus the references' level
    running_centre: bool = False  # every link minus its own running mean
    zero_references: bool = False  # the reference columns enter as 0

    @classmethod
    def from_file_fields(cls, found: Mapping[str, Any]) -> ModelInput:
        """From the fields a model file or checkpoint holds (parsed values): its one
        `model_input` record, or in one written before it was one record, the record's
        fields stored flat. InputError (the caller names the file) where it is neither."""
        names = [f.name for f in fields(cls)]
        flat = [name for name in names if name in found]
        if "model_input" not in found:
            return cls(**{name: found[name] for name in flat})
        if flat:
            raise InputError(f"has both model_input and the flat {flat[0]}: one record says "
                             "how the input is made")
        record = found["model_input"]
        if not isinstance(record, dict) or set(record) - set(names):
            raise InputError(f"model_input {one_line(record, 60)} is not an object of "
                             f"{', '.join(names)}")
        return cls(**record)

    def validate(self, source: Path | str | None = None) -> None:
        """Refuse what this code cannot honour, in one line naming `source`."""
        r = self.reference_settle_s
        if not (isinstance(r, (int, float)) and np.isfinite(r) and r >= 0):
            raise InputError(f"reference_settle_s={r!r} is not a number of seconds >= 0",
                             source)
        if self.running_centre and r > 0:
            raise InputError("running_centre and reference_settle_s > 0 cannot be combined: "
                             "centring already removes every link's own level, and the "
                             "references' raw level taken from centred columns is no room "
                             "offset (set one of them)", source)

    @property
    def levelled(self) -> bool:
        return self.reference_settle_s > 0

    def rows(self, values: np.ndarray) -> np.ndarray:
        """Batch: (T, N) rows as the network's windows are cut from them (float32):
        centred on each column's running mean where asked, else as they are."""
        x = np.asarray(values, dtype=np.float32)
        if not self.running_centre:
            return x
        return (x - running_mean(x)).astype(np.float32)

    def levels(self, t_s: np.ndarray, values: np.ndarray,
               reference_columns: Sequence[int]) -> np.ndarray:
        """Batch: (T,) the references' level in force at each row (NaN before every
        reference is heard; zeros for a model without a level)."""
        t = np.asarray(t_s, dtype=np.float64)
        out = np.zeros(len(t))
        if not self.levelled:
            return out
        refs = np.asarray(values, dtype=np.float32)[:, list(reference_columns)]
        level = ReferenceLevel(self.reference_settle_s)
        for i in range(len(t)):  # the settling rows only: then it is frozen
            out[i] = level.step(float(t[i]), refs[i])
            if level.frozen:
                out[i:] = out[i]
                break
        return out

    def finish(self, windows: np.ndarray, level: np.ndarray | float,
               reference_columns: Sequence[int]) -> np.ndarray:
        """(M, W, N) windows of `rows` in the model's column order, each with the level
        in force at its last tick (M,), as the network reads them (float32; in place
        where `windows` is already a float32 array)."""
        x = np.asarray(windows, dtype=np.float32)
        if self.levelled:
            x -= np.asarray(level, dtype=np.float32).reshape(-1, 1, 1)
        if self.zero_references:
            cols = list(reference_columns)
            x[..., cols] = np.where(np.isfinite(x[..., cols]), np.float32(0), np.nan)
        return x

    def stream(self, n_columns: int, reference_columns: Sequence[int]) -> StreamingInput:
        """The streaming form, for the live estimator (see StreamingInput)."""
        return StreamingInput(self, n_columns, reference_columns)


class StreamingInput:
    """ModelInput tick by tick: each tick's sampled row in, the row the history keeps
    and the level in force out; `finish` as the batch form's. Columns may be added as
    targets join (`grow`); `reference_columns` give the level and stay put."""

    def __init__(self, spec: ModelInput, n_columns: int,
                 reference_columns: Sequence[int]) -> None:
        self.spec = spec
        self._refs = list(reference_columns)
        self._level = ReferenceLevel(spec.reference_settle_s)
        self._sum = np.zeros(n_columns)  # per column: running sums (running_centre)
        self._count = np.zeros(n_columns)

    @property
    def level_ticks(self) -> int:
        """How many ticks the references' level was taken over so far."""
        return self._level.count

    def grow(self, n_new: int) -> None:
        self._sum = np.concatenate([self._sum, np.zeros(n_new)])
        self._count = np.concatenate([self._count, np.zeros(n_new)])

    def step(self, t_s: float, rssi_dbm: np.ndarray) -> tuple[np.ndarray, float]:
        """(row the history keeps, level in force) for the tick at t_s."""
        x = np.asarray(rssi_dbm, dtype=np.float32)
        level = self._level.step(t_s, x[self._refs]) if self.spec.levelled else 0.0
        if not self.spec.running_centre:
            return x, level
        heard = np.isfinite(x)
        self._sum[heard] += x[heard]
        self._count[heard] += 1
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(self._count > 0, self._sum / np.maximum(self._count, 1), np.nan)
        return (x - mean).astype(np.float32), level

    def finish(self, windows: np.ndarray, level: float,
               reference_columns: Sequence[int]) -> np.ndarray:
        return self.spec.finish(windows, level, reference_columns)
