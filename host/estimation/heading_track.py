"""Heading-aware tracking over a recorded column, in the live estimator's steps.

The live estimator (host.runtime.estimator) does, per target and tick with a heading in
force: its heading term learns the new reading, then corrects it
(`HeadingTerm.learn`, `HeadingTerm.corrected`); at ticks that bring a new reading the
filter steps with the network's evidence times the path-loss law of the corrected
reading (host.estimation.path_loss), and the law learns from the posterior. These are
the same steps over a whole recording, for the offline evaluation
(host.evaluate.heading), so that what is scored is what `host.infer` would state.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from host.estimation.antenna import HeadingPattern
from host.estimation.heading_term import HeadingTerm
from host.estimation.path_loss import PathLossEvidence, PathLossSettings
from host.estimation.tracker import BinTracker, TrackSettings, segment_starts

# (recording row, the filter as it stands, the law) -> the loss the pattern learns against
BelievedLoss = Callable[[int, BinTracker, PathLossEvidence], float]


def posterior_loss(row: int, tracker: BinTracker, law: PathLossEvidence) -> float:
    """What the live estimator learns the pattern against: the filter's posterior mean
    of the law's loss (0 before its first step)."""
    return law.loss_db(tracker.post[0]) if tracker.state.started.any() else 0.0


def corrected_column(heard_t_s: np.ndarray, heading_deg: np.ndarray, rssi_dbm: np.ndarray,
                     term: HeadingTerm,
                     history: list[tuple[float, HeadingPattern]] | None = None,
                     every_s: float = 1.0) -> np.ndarray:
    """(T,) a target's held readings minus g(heading), tick by tick as the live estimator
    makes them (the term learns each reading once, by its receive time, then corrects
    it); NaN where the heading or the reading is missing. `history`, where given, gets
    (receive time, the pattern) every `every_s` seconds."""
    rssi = np.asarray(rssi_dbm, dtype=np.float64)
    out = np.full(len(rssi), np.nan)
    next_t = -math.inf
    for i in np.flatnonzero(np.isfinite(heading_deg) & np.isfinite(rssi)).tolist():
        h, y, heard = float(heading_deg[i]), float(rssi[i]), round(float(heard_t_s[i]), 6)
        term.learn(heard, h, y)
        out[i] = term.corrected(h, y)
        if history is not None and heard >= next_t:
            history.append((heard, term.pattern))
            next_t = heard + every_s
    return out


@dataclass(frozen=True)
class HeadingTrack:
    """The filter's posteriors per window, the corrected readings, the law as it ended."""

    posterior: np.ndarray  # (M, B)
    path_loss: PathLossEvidence
    corrected_dbm: np.ndarray | None = None  # (T,) per recording row; NaN: no heading


def track_with_path_loss(probabilities: np.ndarray, t_s: np.ndarray,
                         corrected_dbm: np.ndarray, edges_m: np.ndarray,
                         settings: TrackSettings,
                         path_loss: PathLossSettings | None = None) -> HeadingTrack:
    """Filter one target's (M, B) window probabilities (fresh windows, in time order)
    with the path-loss law of `corrected_dbm` (M,), each window's heading-corrected
    reading (NaN: no heading then, the network alone), as LiveEstimator does."""
    tracker = BinTracker(edges_m, settings)
    law = PathLossEvidence(np.asarray(edges_m, dtype=np.float64),
                           path_loss or PathLossSettings())
    rows = np.zeros(1, dtype=np.int64)
    post = np.zeros((len(t_s), tracker.n_bins))
    for i, (t, y) in enumerate(zip(np.asarray(t_s, dtype=np.float64).tolist(),
                                   np.asarray(corrected_dbm, dtype=np.float64).tolist(),
                                   strict=True)):
        dt = step_s(tracker, t)
        post[i] = tracker.update(t, rows, probabilities[i:i + 1],
                                 extra_likelihood=law.likelihood(dt, y)[None, :])[0]
        law.learn(dt, y, post[i])
    return HeadingTrack(post, law)


def track_segments_with_path_loss(probabilities: np.ndarray, t_s: np.ndarray,
                                  corrected_dbm: np.ndarray, edges_m: np.ndarray,
                                  settings: TrackSettings, segment: np.ndarray,
                                  path_loss: PathLossSettings | None = None) -> np.ndarray:
    """(M, B) track_with_path_loss over windows of several sessions, the filter and the
    law both starting afresh at each new `segment` value (a new session is a new room
    level and a new mount), as track_sequence restarts at one."""
    starts = segment_starts(segment)
    ends = np.append(starts[1:], len(segment))
    post = np.zeros((len(segment), len(edges_m) - 1))
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        post[a:b] = track_with_path_loss(probabilities[a:b], t_s[a:b], corrected_dbm[a:b],
                                         edges_m, settings, path_loss).posterior
    return post


def track_heading(window_t_s: np.ndarray, window_row: np.ndarray, probabilities: np.ndarray,
                  heard_t_s: np.ndarray, heading_deg: np.ndarray, rssi_dbm: np.ndarray,
                  edges_m: np.ndarray, settings: TrackSettings, term: HeadingTerm,
                  path_loss: PathLossSettings | None = None,
                  history: list[tuple[float, HeadingPattern]] | None = None,
                  every_s: float = 1.0,
                  believed_loss: BelievedLoss = posterior_loss) -> HeadingTrack:
    """The live estimator's steps over a recording at the model's tick (the
    simulator's): at every row with a heading the term learns the reading (the
    distance's part, as the filter's posterior has it, added back: HeadingTerm.learn)
    and corrects it; at each fresh window's row (`window_row`, in order, with its
    probabilities) the filter steps with the law of the corrected reading, and the law
    learns from the posterior. `history` gets (receive time, pattern) every `every_s`.
    `believed_loss(row, tracker, law)`: the distance's part the pattern is learned
    against (posterior_loss, what the live estimator does, or a study's alternative)."""
    tracker = BinTracker(edges_m, settings)
    law = PathLossEvidence(np.asarray(edges_m, dtype=np.float64),
                           path_loss or PathLossSettings())
    rssi = np.asarray(rssi_dbm, dtype=np.float64)
    corrected = np.full(len(rssi), np.nan)
    post = np.zeros((len(window_t_s), tracker.n_bins))
    steps = {int(r): k for k, r in enumerate(np.asarray(window_row).tolist())}
    one = np.zeros(1, dtype=np.int64)
    next_t = -math.inf
    for i in range(len(rssi)):
        h, y = float(heading_deg[i]), float(rssi[i])
        if math.isfinite(h) and math.isfinite(y):
            heard = round(float(heard_t_s[i]), 6)
            term.learn(heard, h, y, believed_loss(i, tracker, law))
            corrected[i] = term.corrected(h, y)
            if history is not None and heard >= next_t:
                history.append((heard, term.pattern))
                next_t = heard + every_s
        k = steps.get(i)
        if k is None:
            continue
        t = float(window_t_s[k])
        dt = step_s(tracker, t)
        post[k] = tracker.update(t, one, probabilities[k:k + 1],
                                 extra_likelihood=law.likelihood(
                                     dt, float(corrected[i]))[None, :])[0]
        law.learn(dt, float(corrected[i]), post[k])
    return HeadingTrack(post, law, corrected)


def step_s(tracker: BinTracker, t_s: float, row: int = 0) -> float:
    """Seconds since the filter's last step for `row` (0 before its first)."""
    if row >= len(tracker.state.t_s) or not tracker.state.started[row]:
        return 0.0
    dt = t_s - float(tracker.state.t_s[row])
    return dt if math.isfinite(dt) else 0.0
