"""Physical limits: the ranges outside which a number from a file, a model's metadata,
a message or the command line cannot describe a real recording, so it is refused
before it sizes an allocation or a loop.

These are not tunables (host/core/defaults.py holds those): each is the edge of what
the hardware and a lab session can be, with room to spare. A value past one is a
corrupt or hostile input, and the error says which limit and which value.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from host.core.errors import WifiDistanceError

# --- time -------------------------------------------------------------------------------
TICK_MIN_S = 1e-3  # the coordinator's serial line cannot carry more than 1000 rows/s
TICK_MAX_S = 10.0  # a window of rows 10 s apart describes no walking target
SESSION_MAX_S = 7 * 86_400.0  # a recording's span: a week of continuous capture
SESSION_MAX_ROWS = 20_000_000  # ticks in one session's table (7 days at ~30 ms)
# A jump in time longer than this is a gap (the recorder stopped, a clock reset): the
# replay skips it, rebuild derives no ticks across it and training splits there, rather
# than ticking through it. The authors' recordings hold steps of up to 57 s between rows
# (pos1) that they trained across; a minute keeps those as they are.
GAP_S = 60.0
TIME_MIN_S = -1.0  # a row or record time: seconds since the session started

# --- model shapes -----------------------------------------------------------------------
WINDOW_MAX_ROWS = 4096  # a model's window (rows of input), about 7 minutes at 0.1 s
NODES_MAX = 64  # reference + target columns of a window (the coordinator's table is 16)
BINS_MAX = 1024  # distance classes of a model
DISTANCE_MAX_M = 1000.0  # the radio's range with room to spare; bin edges past it are wrong

# --- the arena and the camera -----------------------------------------------------------
ARENA_MARGIN_M = 2.0  # a camera fix this far outside the nodes' bounding box is not the room
# What RSSI the reference nodes cannot show (host.runtime.estimator: `implausible`):
RSSI_LOUD_DBM = -15.0  # every node at once this loud: each antenna centimetres away
RSSI_SPREAD_MAX_DB = 12.0  # a fixed reference's readings over a window: a radio's fades
#   and a walker's shadow move it a few dB; a spread (SD) past this is no radio's
REFERENCE_SHIFT_MAX_DB = 25.0  # a fixed reference this far from its settled level

# --- files and messages -----------------------------------------------------------------
RECORD_MAX_BYTES = 4096  # one raw.bin record (the longest frame is a few hundred bytes)
MQTT_MESSAGE_MAX_BYTES = 32 * 1024  # a state is ~1 KiB, a layout with 1024 bins ~12 KiB
JSON_MAX_DEPTH = 16  # a layout nests 3 deep
# What the dashboard holds: at most sites x targets x a message, 64 MiB.
DASHBOARD_MAX_SITES = 64
DASHBOARD_MAX_TARGETS = 32  # per site
DASHBOARD_MAX_PENDING = 2000  # updates queued for the server's loop (a flood beyond: dropped)

# --- rates and durations on the command line -------------------------------------------
RATE_MIN_HZ = 0.01
RATE_MAX_HZ = 50.0
DURATION_MAX_S = SESSION_MAX_S


class LimitError(WifiDistanceError, ValueError):
    """A number outside its physical range (one line: what, the value, the range)."""


def check_range(what: str, value: float, low: float, high: float, unit: str = "") -> float:
    """`value` if low <= value <= high (finite), else LimitError naming `what`."""
    if not (math.isfinite(value) and low <= value <= high):
        raise LimitError(f"{what} {value!r}{unit} is outside {low:g}-{high:g}{unit}")
    return value


def check_tick(what: str, tick_s: float) -> float:
    return check_range(what, tick_s, TICK_MIN_S, TICK_MAX_S, " s")


def check_rows(what: str, span_s: float, tick_s: float) -> int:
    """The number of ticks in `span_s` at `tick_s`, refused past SESSION_MAX_ROWS."""
    check_range(f"{what}: span", span_s, 0.0, SESSION_MAX_S, " s")
    rows = math.floor(span_s / tick_s) + 1
    if rows > SESSION_MAX_ROWS:
        raise LimitError(f"{what}: {span_s:g} s at {tick_s:g} s a tick is {rows} rows, "
                         f"more than {SESSION_MAX_ROWS}")
    return rows


def bounded_float(low: float, high: float, unit: str = "",
                  low_ok: bool = True) -> Callable[[str], float]:
    """argparse type: a finite number in [low, high] (or (low, high] without low_ok)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (math.isfinite(value) and (low <= value if low_ok else low < value)
                and value <= high):
            raise argparse.ArgumentTypeError(
                f"{text!r} is outside {'[' if low_ok else '('}{low:g}, {high:g}]{unit}")
        return value
    parse.__name__ = "number"  # argparse names the type in its messages
    return parse
