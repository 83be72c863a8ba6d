"""host.infer's live outputs beyond the terminal: MQTT (`--mqtt`) and the web view (`--web`).

`add_arguments` adds their options to a parser; `open_outputs` builds the sinks the
tick loop writes to (each has write(result, truth) and close(), and a `summary()`
line for the end of the run); `linger` keeps the web view serving once the source
has ended (until Ctrl-C, or --web-linger seconds), then stops it."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

from host.core.cli import non_negative_float
from host.core.limits import RATE_MAX_HZ, RATE_MIN_HZ, bounded_float
from host.core.session import SessionMeta
from host.runtime.mqtt import (
    DEFAULT_RATE_HZ,
    MqttSink,
    add_broker_arguments,
    broker_from_args,
    check_site,
)
from host.runtime.onnx_model import DistanceModel
from host.runtime.state import layout
from host.runtime.truth import CameraTruth
from host.runtime.web import LiveView, WebSink, parse_listen

DEFAULT_SITE = "lab"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_broker_arguments(p)
    g = p.add_argument_group("live outputs (MQTT, web view)")
    g.add_argument("--site", default=DEFAULT_SITE,
                   help="this room's name in MQTT topics and the web view")
    g.add_argument("--mqtt-rate", type=bounded_float(RATE_MIN_HZ, RATE_MAX_HZ, " Hz"),
                   default=DEFAULT_RATE_HZ, metavar="HZ",
                   help="state messages per target per second")
    g.add_argument("--mqtt-raw", action="store_true",
                   help="also publish every tick's per-node RSSI on .../<target>/raw")
    g.add_argument("--web", metavar="[HOST:]PORT",
                   help="serve the live web view (loopback unless HOST is given, e.g. "
                        "0.0.0.0:8080)")
    g.add_argument("--web-linger", type=non_negative_float, metavar="S",
                   help="once a replay or --sim has ended, keep serving the web view "
                        "(which then says 'ended') for S seconds (default: until Ctrl-C)")


class _ViewOutput(WebSink):
    """The web sink that also owns (and closes) its server."""

    def summary(self) -> str:
        return (f"web view {self.view.url}: {self.view.dropped} messages dropped for slow "
                f"browsers, {self.view.refused} requests refused (another Host or Origin)")

    def close(self) -> None:
        super().close()  # the page says "ended"; the server stays until `linger` stops it


def linger(sinks: list[Any], seconds: float | None, ended: bool,
           note: Callable[[str], None]) -> None:
    """Keep serving the web view after the source `ended` (not after Ctrl-C): for
    `seconds`, or until Ctrl-C when None; then stop every web server among `sinks`."""
    views = [sink.view for sink in sinks if isinstance(sink, _ViewOutput)]
    try:
        if views and ended and seconds != 0:
            until = "until Ctrl-C" if seconds is None else f"for {seconds:g} s (--web-linger)"
            note(f"the source has ended; the web view stays at {views[0].url} {until}")
            deadline = time.monotonic() + (seconds if seconds is not None else float("inf"))
            while time.monotonic() < deadline:
                time.sleep(min(0.2, max(0.0, deadline - time.monotonic())))
    except KeyboardInterrupt:
        pass
    finally:
        for view in views:
            view.close()


def open_outputs(args: argparse.Namespace, model: DistanceModel, meta: SessionMeta | None,
                 truth: CameraTruth | None, note: Callable[[str], None]) -> list[Any]:
    """The sinks the flags ask for; raises MqttError / WebError (one line) before any data."""
    if args.mqtt is None and args.web is None:
        return []
    site = check_site(args.site)
    m = model.meta
    arena = layout(meta, site, m.bin_edges_m, m.model_name, m.constant_prediction_m,
                   args.stale_after, args.max_age)
    position = truth.position_at if truth is not None else None
    heading = truth.heading_at if truth is not None else None
    sinks: list[Any] = []
    page = None  # Home Assistant's link to the device's page
    if args.web is not None:
        host, port = parse_listen(args.web)
        view = LiveView(host, port, title=f"wifi-distance: {site}")
        view.start()
        sinks.append(_ViewOutput(view, site, m.bin_edges_m, arena, position, heading))
        note(f"web view: {view.url}")
        page = view.url
    if args.mqtt is not None:
        try:
            sinks.append(MqttSink(broker_from_args(args, note), site, m.bin_edges_m, m.model_name,
                                  arena, note, rate_hz=args.mqtt_rate, raw=args.mqtt_raw,
                                  truth_position=position, truth_heading=heading,
                                  configuration_url=page))
        except Exception:
            for sink in sinks:
                sink.close()
            raise
    return sinks
