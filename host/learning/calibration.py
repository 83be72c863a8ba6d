"""Uncertainty that means what it says: a temperature fitted on held-out predictions.

A model's softmax is not a probability until checked: ctxridge's is a Gaussian of the
inner-CV error spread, the paper's networks are trained on cross-entropy and are
overconfident on windows unlike their training set. A temperature T turns a window's
probabilities p into p^(1/T), renormalised; the tracker (host.core.tracker) uses the
same T as its evidence exponent. T is chosen from a fixed grid to minimise the
negative log-likelihood of the true bin on held-out windows (temperature scaling,
Guo et al. 2017): a proper score, so its minimum is where stated probabilities match
frequencies, and a smooth one, unlike matching the coverage of one interval, which
jumps with a few biased blocks. A tracked recipe gets a second temperature, the
widening of the filtered posterior (`output_temperature`), fitted the same way on the
filter's held-out output: evidence from overlapping windows is not independent, so
the filter is sure of itself beyond what its errors justify.

Honest scoring needs the temperature of each fold fitted without that fold's labels:
`cross_fit` picks fold k's T from the other folds' held-out predictions. The model a
run ships gets the T fitted on every fold's held-out predictions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.core.tracker import TrackSettings, track_sequence, widen

TEMPERATURE_GRID = np.geomspace(1.0, 1000.0, 19)
# The filter's evidence temperature, as a multiple of the window temperature: windows of
# consecutive ticks share W-1 of their W ticks, so the filter must count each less.
EVIDENCE_GRID = np.array([1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 30.0, 50.0, 80.0])
# Fitting the evidence temperature runs G filters over the held-out windows; whole
# sessions are taken until this many windows (the rest would only add time).
EVIDENCE_FIT_WINDOWS = 150_000
# The filtered posterior's blur, in bins (a bin is ~7 cm on the real sessions).
SPREAD_GRID = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 13.0, 16.0])


def softmax(logits: np.ndarray) -> np.ndarray:
    z = np.asarray(logits, dtype=np.float64)
    z = z - z.max(axis=1, keepdims=True)
    p = np.exp(z)
    return p / p.sum(axis=1, keepdims=True)


def temper(probabilities: np.ndarray, temperature: float) -> np.ndarray:
    """p^(1/T), renormalised per row."""
    logp = np.log(np.maximum(np.asarray(probabilities, np.float64), 1e-300)) / temperature
    return softmax(logp)


@dataclass
class FoldEvidence:
    """One fold's held-out windows: what a temperature is fitted and scored on."""

    probabilities: np.ndarray  # (M, B) the model's softmax on the test windows
    y_m: np.ndarray  # (M,) true distance
    t_s: np.ndarray  # (M,) window end times
    segment: np.ndarray  # (M,) restart the tracker where this changes (session)
    edges_m: np.ndarray  # the fold's bin edges


def _nll(p: np.ndarray, fold: FoldEvidence) -> float:
    """Summed −log probability of each window's true bin."""
    true_bin = np.clip(np.searchsorted(fold.edges_m, fold.y_m, side="right") - 1, 0,
                       p.shape[1] - 1)
    return float(-np.log(np.maximum(p[np.arange(len(p)), true_bin], 1e-12)).sum())


def window_nll(fold: FoldEvidence, grid: np.ndarray = TEMPERATURE_GRID) -> np.ndarray:
    """(G,) the tempered window distributions' summed NLL at each grid temperature."""
    return np.array([_nll(temper(fold.probabilities, t), fold) for t in grid])


def tracked(fold: FoldEvidence, settings: TrackSettings) -> np.ndarray:
    """(M, B) the fold's filtered posteriors (evidence temperature from `settings`)."""
    return track_sequence(fold.probabilities, fold.t_s, fold.edges_m, settings, fold.segment)


def evidence_nll(fold: FoldEvidence, settings: TrackSettings,
                 grid: np.ndarray = EVIDENCE_GRID) -> np.ndarray:
    """(G,) the filtered posteriors' summed NLL with the evidence temperature at each grid
    multiple of settings.temperature, over the fold's first sessions (EVIDENCE_FIT_WINDOWS)."""
    # Windows come in session order, each session in time order (make_windows).
    starts = np.flatnonzero(np.append(True, np.diff(fold.segment) != 0))
    ends = np.append(starts[1:], len(fold.segment))
    fit = ends[ends <= EVIDENCE_FIT_WINDOWS]
    n = int(fit[-1]) if len(fit) else int(ends[0])
    part = FoldEvidence(fold.probabilities[:n], fold.y_m[:n], fold.t_s[:n],
                        fold.segment[:n], fold.edges_m)
    posts = track_sequence(part.probabilities, part.t_s, part.edges_m, settings, part.segment,
                           temperatures=settings.temperature * np.asarray(grid))
    return np.array([_nll(p, part) for p in posts])


def output_nll(post: np.ndarray, fold: FoldEvidence,
               grid: np.ndarray = SPREAD_GRID) -> np.ndarray:
    """(G,) the blurred filtered posteriors' summed NLL at each grid spread (bins)."""
    return np.array([_nll(widen(post, float(t)), fold) for t in grid])


def pick_temperature(scores: list[np.ndarray], grid: np.ndarray = TEMPERATURE_GRID) -> float:
    """The grid temperature with the least pooled NLL (1 with nothing to fit on)."""
    if not scores:
        return 1.0
    return float(grid[int(np.argmin(np.sum(scores, axis=0)))])


def cross_fit(scores: list[np.ndarray],
              grid: np.ndarray = TEMPERATURE_GRID) -> tuple[list[float], float]:
    """Each fold's temperature from the other folds' NLL (its own when it is the only
    fold), and the temperature from every fold (for the shipped model)."""
    every = pick_temperature(scores, grid)
    if len(scores) < 2:
        return [every] * len(scores), every
    return [pick_temperature([c for j, c in enumerate(scores) if j != k], grid)
            for k in range(len(scores))], every
