"""Protocols: the paper's random split, purged time blocks, leave one session out."""

from __future__ import annotations

import numpy as np
import pytest

from host.learning.dataset import WindowSet
from host.learning.splits import blocked_splits, loso_splits, make_splits, paper_split


def windows(n_per_session: tuple[int, ...] = (300,), window: int = 20) -> WindowSet:
    parts = []
    for s, n in enumerate(n_per_session):
        end = np.arange(window - 1, window - 1 + n)
        parts.append((end, np.full(n, s)))
    end = np.concatenate([p[0] for p in parts])
    sess = np.concatenate([p[1] for p in parts])
    m = len(end)
    return WindowSet(np.zeros((m, window, 5), np.float32), np.linspace(1, 3, m), end,
                     end * 0.1, sess, tuple(f"s{k}" for k in range(len(n_per_session))))


def test_paper_split_is_a_random_80_20_partition_per_session() -> None:
    ws = windows((300, 100))
    (split,) = paper_split(ws, seed=3)
    assert set(split.train) | set(split.test) == set(range(len(ws)))
    assert not set(split.train) & set(split.test)
    assert np.sum(ws.session[split.test] == 0) == 60
    assert np.sum(ws.session[split.test] == 1) == 20
    assert not np.array_equal(split.test, np.arange(len(split.test)))  # shuffled, not a block
    (again,) = paper_split(ws, seed=3)
    np.testing.assert_array_equal(split.test, again.test)


def test_blocked_folds_are_contiguous_and_purged_by_a_window() -> None:
    ws = windows((500,))
    splits = blocked_splits(ws, n_folds=5)
    assert len(splits) == 5
    tested = np.concatenate([s.test for s in splits])
    assert sorted(tested) == list(range(len(ws)))
    for s in splits:
        assert np.all(np.diff(ws.end_tick[s.test]) == 1)  # one contiguous block
        lo = ws.end_tick[s.test].min() - ws.window + 1
        hi = ws.end_tick[s.test].max()
        start, end = ws.end_tick[s.train] - ws.window + 1, ws.end_tick[s.train]
        # every training window keeps at least W ticks away from every test tick
        assert np.all((end < lo - ws.window) | (start > hi + ws.window))
        assert len(s.train) > 0


def test_loso_holds_out_whole_sessions_and_adapts_on_their_start() -> None:
    ws = windows((200, 300))
    plain = loso_splits(ws)
    assert [set(ws.session[s.test]) for s in plain] == [{0}, {1}]
    assert all(set(ws.session[s.train]) == {1 - k} for k, s in enumerate(plain))
    adapted = loso_splits(ws, adapt_s=5.0)  # 50 ticks at 0.1 s
    s = adapted[1]
    adapt = s.train[ws.session[s.train] == 1]
    assert len(adapt) == 50
    cut = ws.end_tick[adapt].max()
    assert np.all(ws.end_tick[s.test] - ws.window + 1 > cut + ws.window)
    with pytest.raises(ValueError, match="two sessions"):
        loso_splits(windows((100,)))


def test_loso_groups_hold_out_one_session_of_every_layout_per_fold() -> None:
    ws = windows((50,) * 6)
    ws.names = ("day0_s0", "day0_s1", "day1_s0", "day1_s1", "day2_s0", "day2_s1")
    splits = loso_splits(ws, groups=2)
    held = [sorted(ws.names[s] for s in set(ws.session[f.test])) for f in splits]
    assert held == [["day0_s0", "day1_s0", "day2_s0"], ["day0_s1", "day1_s1", "day2_s1"]]
    for f in splits:
        assert not set(ws.session[f.train]) & set(ws.session[f.test])
        assert len(f.train) + len(f.test) == len(ws)
    tested = np.concatenate([f.test for f in splits])
    assert sorted(tested) == list(range(len(ws)))  # every window tested exactly once
    adapted = loso_splits(ws, adapt_s=1.0, groups=2)[0]  # 10 ticks of each held-out session
    for s in (0, 2, 4):
        assert np.sum(ws.session[adapted.train] == s) == 10
    with pytest.raises(ValueError, match="groups"):
        loso_splits(ws, groups=1)


def test_unknown_protocol_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown protocol"):
        make_splits(windows(), "random")
