"""The host's defaults agree with the firmware's where both sides name the same thing."""

from __future__ import annotations

import re
from pathlib import Path

from host.core import defaults

ROOT = Path(__file__).resolve().parents[1]


def firmware_default(name: str) -> int:
    text = (ROOT / "firmware/include/defaults.h").read_text()
    match = re.search(rf"#define {name} (\d+)u?\b", text)
    assert match, f"{name} not in firmware/include/defaults.h"
    return int(match.group(1))


def test_the_nodes_sample_period_is_the_firmwares() -> None:
    assert defaults.NODE_SAMPLE_PERIOD_S * 1000 == firmware_default("DEFAULT_SAMPLE_PERIOD_MS")


def test_the_tick_is_no_finer_than_the_nodes_sample_period() -> None:
    assert defaults.TICK_S >= defaults.NODE_SAMPLE_PERIOD_S


def test_the_long_window_holds_the_paper_window() -> None:
    assert defaults.CONTEXT_WINDOW_TICKS > defaults.WINDOW_TICKS > 0
    assert 0 < defaults.INTERVAL < 1 and defaults.STALE_AFTER_S < defaults.MAX_AGE_S
