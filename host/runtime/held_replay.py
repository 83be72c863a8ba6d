"""A recorded table replayed at the model's tick, as the coordinator would have held it.

The coordinator forwards each node's latest value; the host's tick loop reads
what is in force at every tick. A recording logged at another row interval
(the authors' 0.12 s or 1.05 s rows) is replayed the same way: at each tick of
the model's period the latest row at or before it is in force, so a row is held
until the next one arrives. Windows of the model's W ticks then go through the
exported network in batches, and the forward filter runs over their probabilities as
the live estimator runs it (same settings from the model's metadata, evidence taken
only at ticks that bring a new row): `distance_m` is what `host.infer` would print,
`raw_distance_m` the network's own arg-max. Nothing here knows about training or scoring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.estimation.model_input import in_force, running_mean, tick_rows, zero_columns
from host.estimation.references import reference_level
from host.estimation.tracker import TrackEstimate, stated_summary, track_sequence
from host.runtime.estimator import track_settings
from host.runtime.onnx_model import DistanceModel, ModelError, ModelMetadata

BATCH = 4096


@dataclass(frozen=True)
class HeldEstimates:
    """One estimate per tick whose window is complete (no node still without a value)."""

    t_s: np.ndarray  # (M,) tick time of the window's last tick
    row: np.ndarray  # (M,) index of the recording's row in force at that tick
    distance_m: np.ndarray  # (M,) the estimate host.infer prints (filtered)
    bin: np.ndarray  # (M,) int64, the network's arg-max bin
    raw_distance_m: np.ndarray  # (M,) the network's arg-max distance
    lo_m: np.ndarray  # (M,) the stated central interval
    hi_m: np.ndarray


def running_centred(held: np.ndarray) -> np.ndarray:
    """Each column minus the mean of its ticks so far (the live estimator's running sums)."""
    return (held - running_mean(held)).astype(np.float32)


def _empty() -> HeldEstimates:
    z = np.zeros(0)
    return HeldEstimates(z, z.astype(np.int64), z, z.astype(np.int64), z, z, z)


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
    if meta.running_centre:
        held = running_centred(held)
    if meta.zero_references:
        held = zero_columns(held, [meta.node_ids.index(r) for r in meta.reference_ids])
    w = meta.window
    if len(held) < w:
        return _empty()
    windows = np.lib.stride_tricks.sliding_window_view(held, w, axis=0).transpose(0, 2, 1)
    end = np.flatnonzero(np.isfinite(windows).all(axis=(1, 2)))  # a view: nothing copied yet
    raw = np.zeros(len(end))
    bins = np.zeros(len(end), dtype=np.int64)
    probabilities = np.zeros((len(end), meta.n_classes))
    for start in range(0, len(end), BATCH):
        part = end[start:start + BATCH]
        p = model.predict(np.ascontiguousarray(windows[part]))
        raw[start:start + len(part)] = p.distance_m
        bins[start:start + len(part)] = p.bin
        probabilities[start:start + len(part)] = p.probabilities
    last = end + w - 1
    if not len(end):
        return _empty()
    est = _tracked(meta, ticks[last], rows[last], probabilities)
    return HeldEstimates(ticks[last], rows[last], est.distance_m, bins, raw, est.lo_m, est.hi_m)


def _tracked(meta: ModelMetadata, t_s: np.ndarray, rows: np.ndarray,
             probabilities: np.ndarray) -> TrackEstimate:
    """The filter over the ticks that bring a new row; a held tick states the posterior
    of the last new one (what the live estimator does)."""
    settings, _ = track_settings(meta)
    fresh = np.flatnonzero(np.append(True, np.diff(rows) != 0))
    post = track_sequence(probabilities[fresh], t_s[fresh], np.asarray(meta.bin_edges_m),
                          settings)
    stated = stated_summary(post, np.asarray(meta.bin_edges_m), settings)
    latest = in_force(fresh, np.arange(len(rows)))
    return TrackEstimate(*(np.asarray(a)[latest] for a in (
        stated.distance_m, stated.lo_m, stated.hi_m, stated.probability, stated.bin)))
