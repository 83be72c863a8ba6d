"""host.infer's `--heading-from FILE|-|mqtt`: the one outside heading source it names.

A FILE is read and checked whole before the run (a bad line: one line naming the file
and line, exit 2); `-` reads JSON lines from stdin as they come; `mqtt` subscribes to
`wifi-distance/<site>/+/heading` on the --mqtt broker. The target boards' own gyros
need no flag: their HEADING frames are always used (host.runtime.estimator).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from host.core.errors import InputError
from host.link.heading_input import (
    STDIN,
    HeadingSource,
    HeadingStream,
    HeadingTimeline,
    read_heading_file,
)
from host.runtime.heading_mqtt import MqttHeadings
from host.runtime.mqtt import BrokerSettings

MQTT = "mqtt"


@dataclass
class HeadingInput:
    """An opened outside heading source, with what to say and do at the end."""

    source: HeadingSource
    description: str
    summary: Callable[[], str | None] = lambda: None
    close: Callable[[], None] = lambda: None
    sources: list[HeadingSource] = field(default_factory=list)


def open_heading_input(spec: str, clock: Callable[[], float], max_age_s: float,
                       broker: Callable[[], BrokerSettings | None], site: str,
                       note: Callable[[str], None]) -> HeadingInput:
    """Open `spec` (FILE, '-' or 'mqtt'); raises InputError / MqttError (one line)."""
    if spec == MQTT:
        settings = broker()
        if settings is None:
            raise InputError("--heading-from mqtt needs --mqtt URL (the broker to subscribe "
                             "to)")
        sub = MqttHeadings(settings, site, clock, note, max_age_s)
        sub.start()
        return HeadingInput(sub, f"MQTT {sub.topic}", sub.summary, sub.close)
    if spec == STDIN:
        stream = HeadingStream(sys.stdin, clock, max_age_s)
        stream.start()
        return HeadingInput(stream, "JSON lines on stdin", stream.summary)
    records = read_heading_file(Path(spec))
    timeline = HeadingTimeline("file", records, max_age_s)
    return HeadingInput(timeline, f"{spec} ({len(records)} headings of target(s) "
                                  f"{', '.join(map(str, timeline.targets))})")
