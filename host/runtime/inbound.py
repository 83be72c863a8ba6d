"""JSON from the network (the dashboard's MQTT messages), parsed within bounds.

A message is refused (ValueError, one line) when it is larger than
MQTT_MESSAGE_MAX_BYTES or nests deeper than JSON_MAX_DEPTH, both checked before the
parser runs (Python's json recurses once per level: 100 000 levels is a
RecursionError on the thread that parses). NaN, Infinity and numbers too large for a
float are dropped (they become null) and counted: the page's JSON, and every
browser's parser, has no such numbers.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any

from host.core.limits import JSON_MAX_DEPTH, MQTT_MESSAGE_MAX_BYTES


@dataclass
class InboundJson:
    """Parses payloads; `non_finite` counts the numbers dropped so far."""

    max_bytes: int = MQTT_MESSAGE_MAX_BYTES
    max_depth: int = JSON_MAX_DEPTH
    non_finite: int = 0

    def _constant(self, name: str) -> None:  # NaN, Infinity, -Infinity
        self.non_finite += 1
        return None

    def _float(self, text: str) -> float | None:
        value = float(text)
        if math.isfinite(value):
            return value
        self.non_finite += 1  # 1e999
        return None

    def _int(self, text: str) -> int:
        if len(text) > 20:  # beyond int64: no id or count of ours; also bounds int()'s cost
            raise ValueError(f"an integer of {len(text)} digits")
        return int(text)

    def parse(self, payload: bytes) -> Any:
        if len(payload) > self.max_bytes:
            raise ValueError(f"{len(payload)} bytes, more than {self.max_bytes}")
        text = payload.decode("utf-8")
        depth = nesting_depth(text)
        if depth > self.max_depth:
            raise ValueError(f"nested {depth} deep, more than {self.max_depth}")
        return json.loads(text, parse_constant=self._constant, parse_float=self._float,
                          parse_int=self._int)

    def parse_object(self, payload: bytes) -> dict[str, Any]:
        value = self.parse(payload)
        if not isinstance(value, dict):
            raise ValueError("not a JSON object")
        return value


_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')  # a JSON string, escapes and all
_BRACKET = re.compile(r"[\[\]{}]")


def nesting_depth(text: str) -> int:
    """The deepest [ / { nesting in JSON text, strings skipped (regexes, no recursion:
    a 32 KiB message costs about a millisecond)."""
    depth = deepest = 0
    for bracket in _BRACKET.findall(_STRING.sub('""', text)):
        if bracket in "[{":
            depth += 1
            deepest = max(deepest, depth)
        else:
            depth -= 1
    return deepest
