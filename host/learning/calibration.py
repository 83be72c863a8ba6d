"""Uncertainty that means what it says: a temperature fitted on held-out predictions.

A model's softmax is not a probability until checked: ctxridge's is a Gaussian of the
inner-CV error spread, the paper's networks are trained on cross-entropy and are
overconfident on windows unlike their training set. A temperature T turns a window's
probabilities p into p^(1/T), renormalised; the tracker (host.estimation.tracker) uses the
same T as its evidence exponent. T is chosen from a fixed grid to minimise the
negative log-likelihood of the true bin on held-out windows (temperature scaling,
Guo et al. 2017): a proper score, so its minimum is where stated probabilities match
frequencies, and a smooth one, unlike matching the coverage of one interval, which
jumps with a few biased blocks. A tracked recipe gets the filter's own evidence
temperature, a blur of the filtered posterior and, for the composing walk, its
looseness, fitted the same way on the filter's held-out output (choose_tracking):
evidence from overlapping windows is not independent, so the filter is sure of itself
beyond what its errors justify.

Honest scoring needs the temperature of each fold fitted without that fold's labels:
`cross_fit` picks fold k's T from the other folds' held-out predictions. The model a
run ships gets the T fitted on every fold's held-out predictions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from host.estimation.heading_track import track_segments_with_path_loss
from host.estimation.tracker import (
    TrackSettings,
    blur_matrix,
    posterior_summary,
    segment_starts,
    stated_summary,
    track_sequence,
)
from host.learning.forked import forked_map

TEMPERATURE_GRID = np.geomspace(1.0, 1000.0, 19)
# choose_tracking runs one filter per grid temperature over a fold's held-out windows;
# past this many windows it fits on the fold's first whole sessions (a simulated fold
# holds ~400 000 windows: 19 filters over all of them would need gigabytes, and add
# nothing a few sessions do not already say).
FIT_WINDOWS = 150_000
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


def _true_bin(fold: FoldEvidence, n_bins: int) -> np.ndarray:
    return np.clip(np.searchsorted(fold.edges_m, fold.y_m, side="right") - 1, 0, n_bins - 1)


def _nll(p: np.ndarray, fold: FoldEvidence) -> float:
    """Summed −log probability of each window's true bin."""
    true_bin = _true_bin(fold, p.shape[1])
    return float(-np.log(np.maximum(p[np.arange(len(p)), true_bin], 1e-12)).sum())


def window_nll(fold: FoldEvidence, grid: np.ndarray = TEMPERATURE_GRID) -> np.ndarray:
    """(G,) the tempered window distributions' summed NLL at each grid temperature."""
    return np.array([_nll(temper(fold.probabilities, t), fold) for t in grid])


def tracked(fold: FoldEvidence, settings: TrackSettings) -> np.ndarray:
    """(M, B) the fold's filtered posteriors (evidence temperature from `settings`)."""
    return track_sequence(fold.probabilities, fold.t_s, fold.edges_m, settings, fold.segment)


def head(fold: FoldEvidence, limit: int = FIT_WINDOWS) -> FoldEvidence:
    """The fold's first whole sessions, up to `limit` windows (at least one session);
    windows come in session order, each session in time order (make_windows)."""
    if len(fold.y_m) <= limit:
        return fold
    starts = segment_starts(fold.segment)
    ends = np.append(starts[1:], len(fold.segment))
    fit = ends[ends <= limit]
    n = int(fit[-1]) if len(fit) else int(ends[0])
    return FoldEvidence(fold.probabilities[:n], fold.y_m[:n], fold.t_s[:n],
                        fold.segment[:n], fold.edges_m)


def output_nll(post: np.ndarray, fold: FoldEvidence,
               grid: np.ndarray = SPREAD_GRID) -> np.ndarray:
    """(G,) the blurred filtered posteriors' summed NLL at each grid spread (bins): the
    NLL of widen(post, spread), from the one blurred bin it needs (the true one)."""
    n_bins = post.shape[1]
    true_bin = _true_bin(fold, n_bins)
    out = []
    for spread in grid:
        if spread <= 0:
            p_true = post[np.arange(len(post)), true_bin]
        else:
            rows = blur_matrix(n_bins, round(float(spread), 4))[true_bin]  # (M, B)
            p_true = np.einsum("mi,mi->m", post, rows)
        out.append(float(-np.log(np.maximum(p_true, 1e-12)).sum()))
    return np.array(out)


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


# The stated interval's blur, in bins, searched for the coverage that matches the stated
# share on held-out folds (a split-conformal width): wider than SPREAD_GRID, since a
# short session's held-out blocks can sit far from the rest.
COVERAGE_SPREAD_GRID = np.concatenate([SPREAD_GRID, [20.0, 25.0, 30.0]])


# How much looser than the training tracks' own displacement the composing walk may be
# (host.estimation.tracker): chosen with the temperature on the filter's held-out output, in
# steps of sqrt(2) (the temperature grid's are 1.47; on the shipped recipe's folds the
# held-out NLL is flat between 4 and 8, so a coarser grid would decide by its spacing).
LOOSENESS_GRID = np.geomspace(1.0, 32.0, 11)


@dataclass
class TrackChoice:
    """What the tracked recipe states, chosen on held-out folds."""

    weight: int  # index into the candidate evidences (a blend's mixing weights)
    temperature: float  # the filter's evidence exponent 1/T
    spread_bins: float  # the stated posterior's Gaussian blur
    looseness: float = 1.0  # the composing walk's q is this times the measured one


def loosened(motion: TrackSettings, looseness: float) -> TrackSettings:
    """The motion prior with its composing walk `looseness` times the measured one (the
    box and the smeared walk have none: unchanged)."""
    return replace(motion, walk_m2ps=motion.walk_m2ps * looseness)


def coverage_hits(post: np.ndarray, fold: FoldEvidence, interval: float,
                  grid: np.ndarray = COVERAGE_SPREAD_GRID) -> np.ndarray:
    """(C,) how many of the fold's windows the stated interval (stated_summary) holds at
    each grid blur. The unblurred summary, which every blur's interval is stretched to
    hold, is computed once for the grid rather than once per blur (the same numbers)."""
    width = float(np.mean(np.diff(fold.edges_m)))
    own = posterior_summary(post, fold.edges_m, interval)
    out = []
    for spread in grid:
        st = stated_summary(post, fold.edges_m,
                            TrackSettings(output_spread_m=spread * width, interval=interval),
                            own=own)
        out.append(np.sum((fold.y_m >= st.lo_m) & (fold.y_m <= st.hi_m)))
    return np.array(out)


def choose_tracking(folds: list[list[FoldEvidence]], motions: list[TrackSettings],
                    interval: float,
                    grid: np.ndarray = TEMPERATURE_GRID,
                    looseness: np.ndarray = LOOSENESS_GRID, jobs: int = 1,
                    law_dbm: Sequence[np.ndarray] | None = None
                    ) -> tuple[list[TrackChoice], TrackChoice, list[np.ndarray]]:
    """Per fold (cross-fitted: from the other folds' held-out windows) and for the shipped
    model (from every fold), each fold with its own motion prior (`motions[k]`, from its
    training data): which candidate evidence (`folds[k][a]`, e.g. a blend's
    weights), which looseness of the composing walk (`looseness`; 1 alone for priors
    without one), which evidence temperature and which output blur.

    The candidate, the looseness and the temperature minimise the pooled NLL of the
    filtered, blurred posterior (blur at its NLL-best): evidence from overlapping windows
    is not independent, so the exponent that makes the *filter's* output honest is
    larger than the one that makes one window honest, and the state must move faster
    than the robot to leave a slowly drifting error. The blur of the stated interval is
    then the grid value whose interval covers the stated share of held-out windows most
    nearly (a split-conformal width; the NLL's Gaussian tail is too short for the few
    blocks that sit far from the rest). Returns the per-fold choices, the shipped one,
    and each fold's filtered posteriors under its own choice (with `law_dbm`, per fold
    each held-out window's heading-corrected reading, those posteriors also weigh its
    path-loss law; the choices are made without it). Each fold's grid of
    filters runs in a worker of its own, `jobs` at a time (host.learning.forked)."""
    full, folds = folds, [[head(e) for e in options] for options in folds]
    loose = np.asarray(looseness if all(m.motion_prior == "composing-walk" for m in motions)
                       else [1.0])

    def fold_scores(k: int) -> np.ndarray:
        """(candidates, looseness, temperatures, blurs) fold k's held-out NLL."""
        s = np.zeros((len(folds[k]), len(loose), len(grid), len(SPREAD_GRID)))
        for a, e in enumerate(folds[k]):
            for b, factor in enumerate(loose):
                post = track_sequence(e.probabilities, e.t_s, e.edges_m,
                                      loosened(motions[k], float(factor)), e.segment,
                                      temperatures=grid)
                s[a, b] = [output_nll(p, e) for p in post]
        return s

    scores = forked_map(fold_scores, range(len(folds)), jobs)

    def settings_of(j: int, b: int, g: int) -> TrackSettings:
        return replace(loosened(motions[j], float(loose[b])), temperature=float(grid[g]))

    def best_of(fit_on: list[int]) -> tuple[int, int, int]:
        """The candidate, looseness and temperature of least NLL pooled over `fit_on`."""
        total = np.sum([scores[j] for j in fit_on], axis=0)
        a, b, g, _ = (int(i) for i in np.unravel_index(int(np.argmin(total)), total.shape))
        return a, b, g

    every = list(range(len(folds)))
    fits = [every] + [[j for j in every if j != k] or every for k in every]  # shipped, k
    best = [best_of(fit_on) for fit_on in fits]
    # Every (fold, choice) whose coverage a choice needs, each filtered once, in parallel.
    needed = sorted({(j, *abg) for fit_on, abg in zip(fits, best, strict=True)
                     for j in fit_on})

    def fold_hits(key: tuple[int, int, int, int]) -> np.ndarray:
        """(C,) how many of fold j's windows each grid blur's interval holds."""
        j, a, b, g = key
        return coverage_hits(tracked(folds[j][a], settings_of(j, b, g)), folds[j][a],
                             interval)

    hits = dict(zip(needed, forked_map(fold_hits, needed, jobs), strict=True))

    def choose(fit_on: list[int], abg: tuple[int, int, int]
               ) -> tuple[TrackChoice, tuple[int, int, int]]:
        a, b, g = abg
        held = np.sum([hits[(j, a, b, g)] for j in fit_on], axis=0)
        n = sum(len(folds[j][a].y_m) for j in fit_on)
        c = int(np.argmin(np.abs(held / max(n, 1) - interval)))  # ties: the narrower
        return TrackChoice(a, float(grid[g]), float(COVERAGE_SPREAD_GRID[c]),
                           float(loose[b])), (a, b, g)

    shipped, _ = choose(fits[0], best[0])
    picked = [choose(fit_on, abg) for fit_on, abg in zip(fits[1:], best[1:], strict=True)]

    def fold_post(k: int) -> np.ndarray:
        """Fold k's whole held-out part filtered under its own choice (with `law_dbm`,
        weighing the path-loss law of each window's reading too)."""
        a, b, g = picked[k][1]
        e, settings = full[k][a], settings_of(k, b, g)
        if law_dbm is None:
            return tracked(e, settings)
        return track_segments_with_path_loss(e.probabilities, e.t_s, law_dbm[k], e.edges_m,
                                             settings, e.segment)

    posts = forked_map(fold_post, range(len(folds)), jobs)
    return [ch for ch, _ in picked], shipped, posts
