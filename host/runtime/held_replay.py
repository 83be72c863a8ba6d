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

Given the robot's heading (`RowHeading`), the target's column is corrected as the live
estimator corrects it, before the model's input is made: tick by tick, the pattern
learned label-free from a flat start (host.estimation.heading_term); and the filter
weighs the path-loss law of that corrected reading too (host.estimation.path_loss), as
the live estimator does with a heading in force. (Live learns the pattern against its
posterior; here, as in training's held-out folds, from the readings alone.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.core.errors import InputError
from host.estimation.heading_term import label_free_corrected, law_reading
from host.estimation.heading_track import track_with_path_loss
from host.estimation.model_input import column_order, in_force, tick_rows
from host.estimation.tracker import (
    TrackEstimate,
    segment_starts,
    stated_summary,
    track_sequence,
)
from host.runtime.onnx_model import DistanceModel, ModelError, ModelMetadata
from host.runtime.track_settings import track_settings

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


def _empty() -> HeldEstimates:
    z = np.zeros(0)
    return HeldEstimates(z, z.astype(np.int64), z, z.astype(np.int64), z, z, z)


@dataclass(frozen=True)
class HeldInput:
    """A recording held at the model's tick, in the model's column order, as its windows
    are cut (centred where the model asks), with the references' level in force at each
    tick (subtracted, and the zeroed columns zeroed, per window: ModelInput.finish)."""

    ticks: np.ndarray  # (T,) tick times
    rows: np.ndarray  # (T,) the recording's row in force at each
    held: np.ndarray  # (T, N) float32
    levels: np.ndarray  # (T,)
    reference_columns: list[int]
    # (T,) the target's heading-corrected reading in dBm, NaN where no heading is in
    # force; None without a heading (the path-loss law's evidence)
    corrected_dbm: np.ndarray | None = None


@dataclass(frozen=True)
class WindowProbabilities:
    """The network's output for every complete window of a held recording."""

    t_s: np.ndarray  # (M,) tick time of each window's last tick
    row: np.ndarray  # (M,) the recording's row in force then
    probabilities: np.ndarray  # (M, classes)
    bin: np.ndarray  # (M,) int64 arg-max
    raw_distance_m: np.ndarray  # (M,)
    corrected_dbm: np.ndarray | None = None  # (M,) HeldInput.corrected_dbm at each window


@dataclass(frozen=True)
class RowHeading:
    """The robot's heading at each row of a recording (degrees, NaN: none in force;
    host.learning.heading.tick_headings makes it from camera.csv) and when the target's
    reading in force at each row was received (None: at the row where its column last
    changed to a value, as a recording of readings gives it)."""

    heading_deg: np.ndarray  # (T,)
    heard_t_s: np.ndarray | None = None  # (T,)


def held_input(meta: ModelMetadata, t_s: np.ndarray, rssi_dbm: np.ndarray,
               node_ids: tuple[int, ...], heading: RowHeading | None = None) -> HeldInput:
    """The recording (rows at t_s, columns node_ids) as the model's windows are cut; with
    `heading`, the target's column corrected label-free first (module note)."""
    try:
        cols = column_order(node_ids, meta.node_ids)
    except InputError as exc:
        raise ModelError(f"the recording has {exc}") from None
    values = np.asarray(rssi_dbm, dtype=np.float32)[:, cols]
    target = meta.target_column
    # Latest-value semantics: a node's missing reading keeps its previous value.
    for j in range(values.shape[1]):
        col = values[:, j]
        known = np.isfinite(col)
        last = np.maximum.accumulate(np.where(known, np.arange(len(col)), -1))
        values[:, j] = np.where(last >= 0, col[np.maximum(last, 0)], np.nan)
        if j == target:
            target_last = last
    ticks, rows = tick_rows(t_s, meta.tick_s)
    at_ticks = values[rows]
    corrected = None
    if heading is not None and len(rows):
        t = np.asarray(t_s, dtype=np.float64)
        heard = heading.heard_t_s if heading.heard_t_s is not None else \
            np.where(target_last >= 0, t[np.maximum(target_last, 0)], np.nan)
        tick_heading = np.asarray(heading.heading_deg, dtype=np.float64)[rows]
        at_ticks[:, target] = label_free_corrected(
            np.asarray(heard, dtype=np.float64)[rows], tick_heading, at_ticks[:, target])
        corrected = law_reading(tick_heading, at_ticks[:, target])
    spec = meta.model_input
    refs = [meta.node_ids.index(r) for r in meta.reference_ids]
    return HeldInput(ticks, rows, spec.rows(at_ticks), spec.levels(ticks, at_ticks, refs),
                     refs, corrected)


def window_probabilities(model: DistanceModel, inp: HeldInput) -> WindowProbabilities:
    """The network over every complete window of a held recording, in batches."""
    meta = model.meta
    spec = meta.model_input
    w = meta.window
    held = inp.held
    if len(held) < w:
        z = np.zeros(0)
        return WindowProbabilities(z, z.astype(np.int64), np.zeros((0, meta.n_classes)),
                                   z.astype(np.int64), z)
    windows = np.lib.stride_tricks.sliding_window_view(held, w, axis=0).transpose(0, 2, 1)
    end = np.flatnonzero(np.isfinite(windows).all(axis=(1, 2)))  # a view: nothing copied yet
    raw = np.zeros(len(end))
    bins = np.zeros(len(end), dtype=np.int64)
    probabilities = np.zeros((len(end), meta.n_classes))
    for start in range(0, len(end), BATCH):
        part = end[start:start + BATCH]
        p = model.predict(spec.finish(np.ascontiguousarray(windows[part]),
                                      inp.levels[part + w - 1], inp.reference_columns))
        raw[start:start + len(part)] = p.distance_m
        bins[start:start + len(part)] = p.bin
        probabilities[start:start + len(part)] = p.probabilities
    last = end + w - 1
    corrected = None if inp.corrected_dbm is None else inp.corrected_dbm[last]
    return WindowProbabilities(inp.ticks[last], inp.rows[last], probabilities, bins, raw,
                               corrected)


def replay_held(model: DistanceModel, t_s: np.ndarray, rssi_dbm: np.ndarray,
                node_ids: tuple[int, ...], heading: RowHeading | None = None) -> HeldEstimates:
    """Run `model` over a recording (rows at t_s, columns node_ids) held at its tick,
    with the target corrected for `heading` where it is given."""
    windows = window_probabilities(model, held_input(model.meta, t_s, rssi_dbm, node_ids,
                                                     heading))
    if not len(windows.t_s):
        return _empty()
    est = _tracked(model.meta, windows.t_s, windows.row, windows.probabilities,
                   windows.corrected_dbm)
    return HeldEstimates(windows.t_s, windows.row, est.distance_m, windows.bin,
                         windows.raw_distance_m, est.lo_m, est.hi_m)


def _tracked(meta: ModelMetadata, t_s: np.ndarray, rows: np.ndarray,
             probabilities: np.ndarray,
             corrected_dbm: np.ndarray | None = None) -> TrackEstimate:
    """The filter over the ticks that bring a new row, with the path-loss law of the
    heading-corrected reading where there is one; a held tick states the posterior of
    the last new one (what the live estimator does)."""
    settings, _ = track_settings(meta)
    fresh = segment_starts(rows)
    edges = np.asarray(meta.bin_edges_m)
    if corrected_dbm is None:
        post = track_sequence(probabilities[fresh], t_s[fresh], edges, settings)
    else:
        post = track_with_path_loss(probabilities[fresh], t_s[fresh], corrected_dbm[fresh],
                                    edges, settings).posterior
    stated = stated_summary(post, edges, settings)
    latest = in_force(fresh, np.arange(len(rows)))
    return TrackEstimate(*(np.asarray(a)[latest] for a in (
        stated.distance_m, stated.lo_m, stated.hi_m, stated.probability, stated.bin)))
