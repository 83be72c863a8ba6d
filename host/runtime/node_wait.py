"""A port's watchdog: every reference node the model needs and some target must have
given a valid reading within a time of the first tick, or the run is refused in one
line (a coordinator whose nodes are off would otherwise print "no estimate" forever)."""

from __future__ import annotations

import math

from host.link.source import LinkError
from host.runtime.estimator import LiveEstimator


class NodeWait:
    """Call `check(t_s)` every tick (source clock); it raises LinkError once `wait_s` has
    passed since the first tick without every node heard, and is silent after that."""

    def __init__(self, estimator: LiveEstimator, wait_s: float) -> None:
        self.estimator = estimator
        self.wait_s = wait_s
        self.deadline = math.nan  # set at the first tick; inf once everything was heard

    def check(self, t_s: float) -> None:
        if self.deadline == math.inf:
            return
        if math.isnan(self.deadline):
            self.deadline = t_s + self.wait_s
            return
        if t_s < self.deadline:
            return
        unheard = self.estimator.unheard_references()
        if not self.estimator.target_heard():
            raise LinkError(f"no valid reading from any target node within --node-wait "
                            f"{self.wait_s:g} s of the first tick")
        if unheard:
            raise LinkError(f"no valid reading from reference node(s) "
                            f"{', '.join(map(str, unheard))} within --node-wait "
                            f"{self.wait_s:g} s of the first tick; the model needs them")
        self.deadline = math.inf
