"""Train/test protocols over a WindowSet: `paper`, `blocked` and `loso`.

- paper: a random 80/20 split of the (overlapping) windows of each session. Windows
  that share 19 of their 20 ticks land on both sides, so the test set is nearly a
  copy of the training set: this is what produced the paper's numbers.
- blocked: each session cut into five contiguous time blocks; each block is the test
  set once, and training windows must lie at least W ticks away from it on both
  sides (a purge gap), so no training window overlaps a test window.
- loso: leave one session out (or, with groups, one group of sessions per fold);
  optionally the first `adapt_s` seconds of each held-out session join the training
  set (adaptation to a changed room), with a purge gap of W ticks before the test
  part begins.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from host.core.errors import InputError
from host.learning.dataset import WindowSet

PROTOCOLS = ("paper", "blocked", "loso")


@dataclass
class Split:
    """One train/test partition of a WindowSet (index arrays into it)."""

    protocol: str
    fold: int
    train: np.ndarray
    test: np.ndarray
    description: str = ""
    # loso: the held-out sessions' first adapt_s seconds (also in `train`), so a recipe
    # can adapt on them some other way than retraining (an offset, host.learning.adaptation)
    adapt: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def tested_sessions(self, windows: WindowSet) -> np.ndarray:
        """The sessions this fold tests on (its adaptation windows' included): with the
        heading used, every window of theirs is read corrected label-free (a session's
        labelled pattern would have read the test part's distances)."""
        return np.unique(windows.session[np.concatenate([self.test, self.adapt])])


def paper_split(windows: WindowSet, seed: int = 0, test_fraction: float = 0.2) -> list[Split]:
    """The paper's protocol: within each session, windows shuffled and split 80/20."""
    rng = np.random.default_rng(seed)
    train, test = [], []
    for s in np.unique(windows.session):
        idx = rng.permutation(np.flatnonzero(windows.session == s))
        n_test = max(1, int(round(test_fraction * len(idx))))
        test.append(idx[:n_test])
        train.append(idx[n_test:])
    return [Split("paper", 0, np.sort(np.concatenate(train)), np.sort(np.concatenate(test)),
                  f"random {1 - test_fraction:.0%}/{test_fraction:.0%} of windows per session")]


def tick_span(windows: WindowSet, index: np.ndarray) -> tuple[int, int]:
    """The first and last tick that the windows at `index` (of one session) cover."""
    return (int(windows.end_tick[index].min()) - windows.window + 1,
            int(windows.end_tick[index].max()))


def purged(windows: WindowSet, members: np.ndarray, lo: int, hi: int,
           purge: int) -> np.ndarray:
    """Windows of `members` whose ticks all lie more than `purge` ticks outside [lo, hi]."""
    start = windows.end_tick[members] - windows.window + 1
    end = windows.end_tick[members]
    far = (end < lo - purge) | (start > hi + purge)
    return members[far]


def blocked_splits(windows: WindowSet, n_folds: int = 5, purge: int | None = None) -> list[Split]:
    """Contiguous time folds per session with a purge gap (default W ticks) each side."""
    purge = windows.window if purge is None else purge
    folds: list[tuple[list[np.ndarray], list[np.ndarray]]] = [([], []) for _ in range(n_folds)]
    for s in np.unique(windows.session):
        members = np.flatnonzero(windows.session == s)
        order = members[np.argsort(windows.end_tick[members], kind="stable")]
        for k, block in enumerate(np.array_split(order, n_folds)):
            if len(block) == 0:
                continue
            folds[k][0].append(purged(windows, members, *tick_span(windows, block), purge))
            folds[k][1].append(block)
    splits = []
    for k, (train, test) in enumerate(folds):
        if not test:
            continue
        splits.append(Split("blocked", k, np.sort(np.concatenate(train)),
                            np.sort(np.concatenate(test)),
                            f"time block {k + 1}/{n_folds}, purge {purge} ticks"))
    return splits


def loso_splits(windows: WindowSet, adapt_s: float = 0.0, purge: int | None = None,
                groups: int = 0) -> list[Split]:
    """Leave sessions out: one fold per session, or (groups = G) the sessions dealt into G
    folds in name order, session i into fold i mod G, each fold held out once.

    Dealt in turn, sessions named by layout then take (day0_s0, day0_s1, ..., day1_s0,
    ...) give folds that each hold out one session of every layout: a new session in a
    known room, with every room still in training. The first `adapt_s` seconds of each
    held-out session may join the training set, with a purge gap of W ticks after them.
    """
    purge = windows.window if purge is None else purge
    sessions = np.unique(windows.session)
    if len(sessions) < 2:
        raise InputError("loso needs at least two sessions")
    if groups < 0 or groups == 1:
        raise InputError(f"loso groups must be 0 (one session per fold) or >= 2, not {groups}")
    order = sorted(sessions, key=lambda s: windows.names[s])
    n_folds = len(order) if groups == 0 else min(groups, len(order))
    splits = []
    for k in range(n_folds):
        held_out = order[k::n_folds]
        train, test, adapted = [np.flatnonzero(~np.isin(windows.session, held_out))], [], []
        for s in held_out:
            adapt, rest = adaptation_part(windows, s, adapt_s, purge)
            train.append(adapt)
            test.append(rest)
            adapted.append(adapt)
        desc = "held out " + ", ".join(windows.names[s] for s in held_out)
        if adapt_s > 0:
            desc += f", each adapted on its first {adapt_s:g} s"
        splits.append(Split("loso", k, np.sort(np.concatenate(train)),
                            np.sort(np.concatenate(test)), desc,
                            np.sort(np.concatenate(adapted)).astype(np.int64)))
    return splits


def adaptation_part(windows: WindowSet, session: int, adapt_s: float,
                     purge: int) -> tuple[np.ndarray, np.ndarray]:
    """A held-out session's first adapt_s seconds (training) and the purged rest (test)."""
    held = np.flatnonzero(windows.session == session)
    if adapt_s <= 0:
        return held[:0], held
    adapt = held[windows.t_s[held] - windows.t_s[held].min() < adapt_s]
    if not len(adapt):
        return adapt, held
    cut = int(windows.end_tick[adapt].max())
    return adapt, held[windows.end_tick[held] - windows.window + 1 > cut + purge]


def make_splits(windows: WindowSet, protocol: str, seed: int = 0, n_folds: int = 5,
                adapt_s: float = 0.0, loso_groups: int = 0) -> list[Split]:
    if protocol == "paper":
        return paper_split(windows, seed)
    if protocol == "blocked":
        return blocked_splits(windows, n_folds)
    if protocol == "loso":
        return loso_splits(windows, adapt_s, groups=loso_groups)
    raise InputError(f"unknown protocol {protocol!r} (have: {', '.join(PROTOCOLS)})")
