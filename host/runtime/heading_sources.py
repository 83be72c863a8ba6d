"""host.infer's `--heading-from FILE|-|mqtt|camera`: the one outside heading source it names.

A FILE is read and checked whole before the run (a bad line: one line naming the file
and line, exit 2); `-` reads JSON lines from stdin as they come; `mqtt` subscribes to
`wifi-distance/<site>/+/heading` on the --mqtt broker; `camera` takes a replayed
session's camera.csv headings (the marker's, or the travel direction) for its camera's
target. The target boards' own gyros
need no flag: their HEADING frames are always used (host.runtime.estimator).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from host.core.camera_file import read_camera
from host.core.errors import InputError
from host.core.session import CAMERA_FILE, SessionMeta
from host.link.heading_input import (
    SOURCE_CAMERA,
    STDIN,
    HeadingSource,
    HeadingStream,
    HeadingTimeline,
    camera_headings,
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


def open_heading_input(spec: str, clock: Callable[[], float], max_age_s: float,
                       broker: Callable[[], BrokerSettings | None], site: str,
                       note: Callable[[str], None], live: bool = False,
                       session: tuple[Path, SessionMeta] | None = None) -> HeadingInput:
    """Open `spec` (FILE, '-', 'mqtt' or 'camera'); `live`: the source is a port, whose
    clock no file can be on; `session`: a replayed session's directory and metadata.
    Raises InputError / MqttError (one line)."""
    if spec == SOURCE_CAMERA:
        return _camera_input(session, max_age_s)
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
    if live:
        raise InputError(f"--heading-from {spec}: a file's t_s is on a recording's clock; "
                         "with --port give '-' (a live stream on stdin) or 'mqtt'")
    records = read_heading_file(Path(spec))
    timeline = HeadingTimeline("file", records, max_age_s)
    return HeadingInput(timeline, f"{spec} ({len(records)} headings of target(s) "
                                  f"{', '.join(map(str, timeline.targets))})")


def _camera_input(session: tuple[Path, SessionMeta] | None, max_age_s: float) -> HeadingInput:
    if session is None:
        raise InputError("--heading-from camera needs a recorded session with camera.csv "
                         "(--replay DIR, --sim or the demo)")
    directory, meta = session
    path = directory / CAMERA_FILE
    if not path.is_file() or not meta.target_ids:
        raise InputError("no camera.csv (or no target in session.json): no camera heading",
                         path)
    target = int(meta.extra.get("truth_target", meta.target_ids[0]))
    timeline = camera_headings(read_camera(path, torn_tail_ok=True), target, max_age_s)
    if not timeline.targets:
        raise InputError("no trusted frame with a heading (an older camera.csv, or no "
                         "marker and no motion)", path)
    return HeadingInput(timeline, f"{path} (the camera's headings of target {target})")
