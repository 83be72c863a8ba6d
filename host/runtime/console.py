"""host.infer on a terminal: one status line per target, rewritten in place, under a legend.

Scrolling a line per target per tick (20 a second) buries what matters; on a
terminal the estimates are instead shown as a block of one line per target that is
redrawn at most `refresh_s` apart (and once more at the end, so the last tick is
always what stays on screen). Notes (link events) are printed above the block.
Piped output, or `--lines`, keeps the full per-tick lines (`TextWriter`).
"""

from __future__ import annotations

import os
import time
from typing import IO

from host.core.defaults import INTERVAL
from host.runtime.output import NO_TRUTH, TextWriter, TickRows, TruthColumns
from host.runtime.tick_result import TickResult

CURSOR_UP_LINES = "\x1b[{}F"  # to the start of the line n lines up
CLEAR_TO_END = "\x1b[J"
DEFAULT_REFRESH_S = 0.1


def legend(node_labels: tuple[str, ...], interval_level: float = INTERVAL) -> list[str]:
    refs = ", ".join(label for label in node_labels if label != "target")
    return [
        "# one line per target, updated in place; columns:",
        "#   TIME s  target ID  DISTANCE m  [low, high] m  p=probability of that distance "
        "bin  bin N [low, high) m",
        f"#   [low, high] m: the stated {interval_level:.0%} interval, meant to hold the "
        f"true distance {interval_level:.0%} of the time (--interval sets the level)",
        f"#   | age: seconds since each node's last reading (the target's own id, then "
        f"reference nodes {refs})",
        "#   | truth: camera distance, MAE: running error beside the constant baseline's "
        "(estimates)",
        "#   DEGRADED / no estimate: why the estimate is not to be trusted or absent",
    ]


class ConsoleWriter(TextWriter):
    """The status block: TextWriter's line for each target, rewritten in place."""

    def __init__(self, stream: IO[str], bin_edges_m: list[float],
                 node_labels: tuple[str, ...], refresh_s: float = DEFAULT_REFRESH_S) -> None:
        super().__init__(stream, bin_edges_m)
        self.refresh_s = refresh_s
        self.width = _columns(stream)  # a wrapped line would break the redraw: cut it
        self._lines: dict[int, str] = {}  # target -> its latest line, in first-seen order
        self._drawn = 0  # lines of the block on screen now
        self._last_draw = -float("inf")
        self._pending = False  # lines changed since the last draw
        self._node_labels = node_labels
        self._legend_shown = False  # shown with the first result, which gives the level

    def _legend(self, interval_level: float = INTERVAL) -> None:
        if not self._legend_shown:
            self._legend_shown = True
            self.stream.write("\n".join(legend(self._node_labels, interval_level)) + "\n")
            self.stream.flush()

    def write(self, result: TickResult, truth: TruthColumns = NO_TRUTH) -> None:
        self._legend(result.interval_level)
        rows = TickRows(result, self.edges)
        for row in range(len(rows)):
            line = self.format_row(rows, row, truth).rstrip("\n")
            self._lines[rows.target[row]] = line[:self.width - 1] if self.width else line
        self._pending = True
        now = time.monotonic()
        if now - self._last_draw >= self.refresh_s:
            self._draw()
            self._last_draw = now

    def _erase(self) -> str:
        return (CURSOR_UP_LINES.format(self._drawn) + CLEAR_TO_END) if self._drawn else ""

    def _draw(self) -> None:
        self.stream.write(self._erase() + "".join(line + "\n" for line in self._lines.values()))
        self.stream.flush()
        self._drawn = len(self._lines)
        self._pending = False

    def pause(self) -> None:
        """Take the block off the screen (to print a note where it was)."""
        self.stream.write(self._erase())
        self.stream.flush()
        self._drawn = 0

    def resume(self) -> None:
        self._draw()

    def close(self) -> None:
        self._legend()
        if self._pending or not self._drawn:
            self._draw()
        super().close()


def _columns(stream: IO[str]) -> int:
    """The terminal's width (0 when unknown: lines are left whole)."""
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return 0
