"""The live estimator's heading evidence: per target, its heading term and path-loss law.

With a heading in force for a target (host.link.heading_input's sources), the target's
reading minus the pattern g(heading) (host.estimation.heading_term: learned label-free
from a flat start as the session runs, or fixed from a fitted file, `antenna`) is
evidence of its own: the filter multiplies the network's evidence by the path-loss law
of the corrected reading (host.estimation.path_loss, its level and spread learned
label-free against the filter's posterior). The live estimator (host.runtime.estimator)
keeps one `HeadingEvidence` and asks it, tick by tick, for the corrected readings
(`corrected`), the laws' likelihoods for the rows its filter steps (`likelihoods`,
then `learn` from the posterior they gave) and each target's pattern (`patterns`).
It lives apart from the estimator so that the windows' trust rules and the heading's
evidence can change separately; host.estimation.heading_track runs the same steps over
a whole recording for the offline evaluation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from host.estimation.antenna import HeadingPattern
from host.estimation.heading_term import HeadingTerm, PatternState
from host.estimation.heading_track import step_s
from host.estimation.path_loss import PathLossEvidence, PathLossSettings
from host.estimation.tracker import BinTracker

# The path-loss law's settings where a heading is in force (None turns the law off).
PATH_LOSS = PathLossSettings()


class HeadingEvidence:
    """Per target, from its first heading: the pattern removed from its readings and
    the path-loss law of what that leaves; and this tick's corrected readings."""

    def __init__(self, antenna: HeadingPattern | None = None,
                 path_loss: PathLossSettings | None = PATH_LOSS) -> None:
        self.antenna = antenna
        self.path_loss = path_loss
        self.terms: dict[int, HeadingTerm] = {}
        self.laws: dict[int, PathLossEvidence] = {}  # None settings: never filled
        self.corrected_now = np.zeros(0)  # per target row; NaN: no heading in force

    def corrected(self, rssi: np.ndarray, age: np.ndarray, t_s: float, heading: np.ndarray,
                  node_ids: Sequence[int], target_ids: Sequence[int],
                  tracker: BinTracker | None) -> np.ndarray:
        """The tick's samples with each target's heading term removed, where a heading is
        in force (the term learning from each new reading first)."""
        self.corrected_now = np.full(len(target_ids), np.nan)
        if not np.isfinite(heading).any():
            return rssi
        out = rssi.copy()
        column = {node_id: j for j, node_id in enumerate(node_ids)}
        for row, target in enumerate(target_ids):
            j = column[target]
            if not (np.isfinite(heading[row]) and np.isfinite(rssi[j])):
                continue
            term = self.terms.get(target)
            if term is None:
                term = self.terms[target] = HeadingTerm(self.antenna)
            term.learn(round(t_s - float(age[j]), 6), float(heading[row]), float(rssi[j]),
                       self.believed_loss_db(row, target, tracker))
            out[j] = term.corrected(float(heading[row]), float(rssi[j]))
            self.corrected_now[row] = out[j]
        return out

    def believed_loss_db(self, row: int, target: int, tracker: BinTracker | None) -> float:
        """The distance's part of the target's reading as its filter believes it (0
        without the law or before the filter's first step): the pattern is learned from
        what that leaves (HeadingTerm.learn)."""
        law = self.laws.get(target)
        if law is None or tracker is None or row >= len(tracker.post) \
                or not tracker.state.started[row]:
            return 0.0
        return law.loss_db(tracker.post[row])

    def likelihoods(self, t_s: float, rows: np.ndarray, target_ids: Sequence[int],
                    tracker: BinTracker
                    ) -> tuple[list[PathLossEvidence | None], list[float], np.ndarray | None]:
        """For the filter's rows about to step: each one's law (None without a heading in
        force), the seconds its reading stands for, and their likelihoods (None: no row
        has a heading, the network's evidence alone)."""
        laws: list[PathLossEvidence | None] = [None] * len(rows)
        dts = [0.0] * len(rows)
        if self.path_loss is None or not np.isfinite(self.corrected_now).any():
            return laws, dts, None
        likelihood = np.ones((len(rows), tracker.n_bins))
        for k, row in enumerate(rows.tolist()):
            if row >= len(self.corrected_now) or not np.isfinite(self.corrected_now[row]):
                continue
            target = target_ids[row]
            law = self.laws.get(target)
            if law is None:
                law = self.laws[target] = PathLossEvidence(tracker.edges, self.path_loss)
            laws[k], dts[k] = law, step_s(tracker, t_s, row)
            likelihood[k] = law.likelihood(dts[k], float(self.corrected_now[row]))
        return laws, dts, likelihood

    def learn(self, laws: Sequence[PathLossEvidence | None], dts: Sequence[float],
              rows: np.ndarray, post: np.ndarray) -> None:
        """The laws' EM step, each with the posterior its row's filter step gave."""
        for k, law in enumerate(laws):
            if law is not None:
                law.learn(dts[k], float(self.corrected_now[rows[k]]), post[k])

    def patterns(self, target_ids: Sequence[int]) -> tuple[PatternState | None, ...]:
        """Per target, how settled its pattern is and its law's state (empty: no target
        has had a heading yet)."""
        if not self.terms:
            return ()
        out = []
        for target in target_ids:
            term = self.terms.get(target)
            law = self.laws.get(target)
            state = term.state() if term is not None else None
            if state is not None and law is not None:
                state = replace(state, path_loss=law.state())
            out.append(state)
        return tuple(out)
