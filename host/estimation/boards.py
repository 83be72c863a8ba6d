"""A target made of several boards on one robot, facing different ways, fused as one.

Each board's antenna pattern turns with the robot; boards mounted to face different
ways see different parts of their patterns at any heading, so their mean varies less
with heading than any one of them (host.evaluate --heading-sim --boards: 2 boards
leave about two thirds of one board's heading term, 4 about half). A layout groups
them: `"target_groups": [[0, 5], ...]`, the first id naming the fused target.

The fused reading: each board's reading minus its own running mean, averaged over the
boards heard within `max_age_s`, plus the mean of the boards' running means. So a
board that falls silent, whose chip may read several dB above the others, does not
move the fused level; only the shared, distance-driven part and what is left of the
heading term remain.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from host.core.errors import InputError


def parse_target_groups(raw: object, where: str = "target_groups") -> list[tuple[int, ...]]:
    """`[[0, 5], [6, 7, 8]]` checked: integer ids, two or more per group, none twice."""
    if not isinstance(raw, list) or not all(isinstance(g, list) for g in raw):
        raise InputError(f"{where}: expected a list of lists of node ids, e.g. [[0, 5]]")
    seen: set[int] = set()
    groups = []
    for g in raw:
        if len(g) < 2 or not all(isinstance(n, int) and not isinstance(n, bool) for n in g):
            raise InputError(f"{where}: {g!r} is not a group of two or more integer node ids")
        if seen & set(g) or len(set(g)) != len(g):
            raise InputError(f"{where}: node {sorted(seen & set(g) or g)[0]} is in more than "
                             "one place")
        seen |= set(g)
        groups.append(tuple(g))
    return groups


class BoardGroups:
    """The fusion of grouped boards' readings, reading by reading (module note)."""

    def __init__(self, groups: Iterable[Sequence[int]], max_age_s: float) -> None:
        self.groups = [tuple(int(n) for n in g) for g in groups]
        self.max_age_s = max_age_s
        self._target = {n: g[0] for g in self.groups for n in g}
        self._members = {g[0]: g for g in self.groups}
        self._latest: dict[int, tuple[float, float]] = {}
        self._sum: dict[int, float] = {}
        self._count: dict[int, int] = {}

    def target_of(self, node_id: int) -> int | None:
        return self._target.get(node_id)

    @property
    def members(self) -> set[int]:
        return set(self._target)

    def fuse(self, t_s: float, node_id: int, rssi_dbm: float) -> tuple[int, float]:
        """(the fused target's id, its reading now) after `node_id`'s reading."""
        target = self._target[node_id]
        self._latest[node_id] = (t_s, rssi_dbm)
        self._sum[node_id] = self._sum.get(node_id, 0.0) + rssi_dbm
        self._count[node_id] = self._count.get(node_id, 0) + 1
        deviations, levels = [], []
        for member in self._members[target]:
            if member not in self._latest:
                continue
            mean = self._sum[member] / self._count[member]
            levels.append(mean)
            heard_t, value = self._latest[member]
            if t_s - heard_t <= self.max_age_s:
                deviations.append(value - mean)
        fused = sum(deviations) / len(deviations) + sum(levels) / len(levels)
        return target, fused if math.isfinite(fused) else rssi_dbm
