"""What the room does to every link: the reference nodes' common-mode level.

The four reference nodes never move, so a change in their mean RSSI between sessions
is the room (people, doors, humidity, a re-seated access point, another radio's gain)
and not the robot: the paper's "changes in the environment". Pos1's target reads
about 13 dB below the 31-05 sessions', and so do its references; target minus the
references' mean differs by only a few dB between those sessions.

`ReferenceLevel` is that level, tick by tick: the running mean of the references' mean
from the first tick at which every reference is heard until `settle_s` has passed,
then frozen (RSSI only, no label). Subtracting it from every column expresses all
links relative to the room's level at the start of the session, so a model trained in
one session's level can read another's. It is causal, so training, the held replay and
the live estimator read the same level at every tick (host.estimation.model_input).
"""

from __future__ import annotations

import numpy as np

from host.core.defaults import REFERENCE_SETTLE_S


class ReferenceLevel:
    """The references' level, tick by tick: the running mean of their mean from the first
    tick at which every reference is heard until `settle_s` has passed, then frozen."""

    def __init__(self, settle_s: float = REFERENCE_SETTLE_S) -> None:
        self.settle_s = float(settle_s)
        self.total, self.count = 0.0, 0
        self.first_t: float | None = None
        self.frozen = False

    def step(self, t_s: float, references: np.ndarray) -> float:
        """The level in force at t_s, given the references' readings then (float32, as
        the network's input is): NaN until every reference has been heard."""
        refs = np.asarray(references, dtype=np.float32)
        if not self.frozen and np.isfinite(refs).all():
            if self.first_t is None:
                self.first_t = t_s
            if t_s - self.first_t <= self.settle_s:
                self.total += float(refs.mean())
                self.count += 1
            else:
                self.frozen = True
        return self.total / self.count if self.count else float("nan")
