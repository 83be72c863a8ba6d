"""A recorded table replayed at the model's tick, as the coordinator would have held it.

The coordinator forwards each node's latest value; the host's tick loop reads
what is in force at every tick. A recording logged at another row interval
(the authors' 0.12 s or 1.05 s rows) is replayed the same way: at each tick of
the model's period the latest row at or before it is in force, so a row is held
until the next one arrives. Windows of the model's W ticks then go through the
exported network in batches. Nothing here knows about training or scoring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.core.references import reference_level
from host.runtime.onnx_model import DistanceModel, ModelError

BATCH = 4096


@dataclass(frozen=True)
class HeldEstimates:
    """One estimate per tick whose window is complete (no node still without a value)."""

    t_s: np.ndarray  # (M,) tick time of the window's last tick
    row: np.ndarray  # (M,) index of the recording's row in force at that tick
    distance_m: np.ndarray  # (M,) the model's estimate
    bin: np.ndarray  # (M,) int64


def tick_rows(t_s: np.ndarray, tick_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Tick times from the first row on, and the index of the row in force at each."""
    t_s = np.asarray(t_s, dtype=np.float64)
    if len(t_s) == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    ticks = t_s[0] + np.arange(int(np.floor((t_s[-1] - t_s[0]) / tick_s + 1e-9)) + 1) * tick_s
    rows = np.searchsorted(t_s, ticks + 1e-9, side="right") - 1
    return ticks, rows.astype(np.int64)


def replay_held(model: DistanceModel, t_s: np.ndarray, rssi_dbm: np.ndarray,
                node_ids: tuple[int, ...]) -> HeldEstimates:
    """Run `model` over a recording (rows at t_s, columns node_ids) held at its tick."""
    meta = model.meta
    missing = [n for n in meta.node_ids if n not in node_ids]
    if missing:
        raise ModelError(f"the recording has no column for node(s) {missing} the model reads "
                         f"(it has {list(node_ids)})")
    cols = [node_ids.index(n) for n in meta.node_ids]
    values = np.asarray(rssi_dbm, dtype=np.float32)[:, cols]
    # Latest-value semantics: a node's missing reading keeps its previous value.
    for j in range(values.shape[1]):
        col = values[:, j]
        known = np.isfinite(col)
        last = np.maximum.accumulate(np.where(known, np.arange(len(col)), -1))
        values[:, j] = np.where(last >= 0, col[np.maximum(last, 0)], np.nan)
    ticks, rows = tick_rows(t_s, meta.tick_s)
    held = values[rows]
    if meta.reference_settle_s > 0:
        # A model trained relative to the references' level reads every link minus
        # the references' mean over the first settle seconds, as the live estimator does.
        refs = [meta.node_ids.index(r) for r in meta.reference_ids]
        complete = np.flatnonzero(np.isfinite(held[:, refs]).all(axis=1))
        start = complete[0] if len(complete) else 0
        level = reference_level(ticks[start:], held[start:], refs, meta.reference_settle_s)
        held = held - np.float32(level)
    w = meta.window
    if len(held) < w:
        empty = np.zeros(0)
        return HeldEstimates(empty, empty.astype(np.int64), empty, empty.astype(np.int64))
    windows = np.lib.stride_tricks.sliding_window_view(held, w, axis=0).transpose(0, 2, 1)
    end = np.flatnonzero(np.isfinite(windows).all(axis=(1, 2)))  # a view: nothing copied yet
    distance = np.zeros(len(end))
    bins = np.zeros(len(end), dtype=np.int64)
    for start in range(0, len(end), BATCH):
        part = end[start:start + BATCH]
        p = model.predict(np.ascontiguousarray(windows[part]))
        distance[start:start + len(part)] = p.distance_m
        bins[start:start + len(part)] = p.bin
    last = end + w - 1
    return HeldEstimates(ticks[last], rows[last], distance, bins)
