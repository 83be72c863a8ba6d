"""Wall time per stage of a pipeline, for the model card and the training benchmark."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager


class StageClock:
    """`with clock("train_s"): ...` adds that block's wall seconds to stages["train_s"]."""

    def __init__(self) -> None:
        self.stages: dict[str, float] = {}
        self._start = time.monotonic()

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        start = time.monotonic()
        try:
            yield
        finally:
            self.stages[name] = self.stages.get(name, 0.0) + time.monotonic() - start

    def total(self) -> float:
        return time.monotonic() - self._start
