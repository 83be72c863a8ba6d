"""`python -m host.dashboard --mqtt URL [--web [HOST:]PORT]`: every room on one page.

Subscribes to wifi-distance/# on the broker that the rooms' `host.infer --mqtt`
processes publish to (each with its own `--site`), and serves the same live page
as `host.infer --web`, with one section per site and every target in it. The
page shows a site offline when its host.infer says so or its last will fires, and
its targets' last estimates greyed out as offline, not `ok`.

`--forget SITE` (repeatable) clears what the broker retains for a site that is gone
(its availability, layout and Home Assistant discovery configs: empty retained
messages), so neither this page nor Home Assistant shows it again, and exits; a
dashboard that is running takes the site off its page at once.

Exit status: 0 on Ctrl-C or SIGTERM (or once --forget is done), 2 for a broker URL
or web address that cannot be used, or a --forget site the broker holds nothing of
(one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from typing import Any

import paho.mqtt.client as mqtt

from host.core.cli import make_parser, run_tool
from host.runtime.inbound import InboundJson
from host.runtime.mqtt import (
    BASE_TOPIC,
    OFFLINE,
    ONLINE,
    BrokerSettings,
    MqttError,
    add_broker_arguments,
    broker_from_args,
    site_ok,
    unreachable_hint,
)
from host.runtime.mqtt import make_client as make_mqtt_client
from host.runtime.web import LiveView, parse_listen

TOOL = "host.dashboard"
DEFAULT_WEB = "8080"


def build_parser() -> argparse.ArgumentParser:
    p = make_parser(TOOL, __doc__)
    add_broker_arguments(p, required=True)
    p.add_argument("--web", metavar="[HOST:]PORT", default=DEFAULT_WEB,
                   help="where to serve the page (loopback unless HOST is given, e.g. "
                        "0.0.0.0:8080)")
    p.add_argument("--topic", default=f"{BASE_TOPIC}/#",
                   help="subscription")
    p.add_argument("--forget", action="append", metavar="SITE",
                   help="clear the broker's retained topics of SITE (a room that is gone) "
                        "and exit")
    return p


def _note(text: str) -> None:
    # one write, newline included: MQTT's thread notes too, and print's separate write of
    # the newline let two notes run into one line
    sys.stderr.write(f"# {text}\n")
    sys.stderr.flush()


class Relay:
    """MQTT messages in, LiveView updates out (on paho's thread)."""

    def __init__(self, view: LiveView, topic: str, settings: BrokerSettings) -> None:
        self.view = view
        self.topic = topic
        self.settings = settings
        self.messages = 0
        self.malformed = 0
        self.sites: set[str] = set()
        self.json = InboundJson()
        self._warned: set[str] = set()
        self._connected_once = False
        self._said_unreachable = False

    def on_connect(self, client: mqtt.Client, userdata: Any, flags: Any, reason_code: Any,
                   properties: Any) -> None:
        if getattr(reason_code, "is_failure", False):
            _note(f"MQTT: the broker refused the connection: {reason_code}")
            return
        client.subscribe(self.topic, qos=1)
        _note("MQTT: " + ("reconnected" if self._connected_once else "connected")
              + f", subscribed to {self.topic}")
        self._connected_once = True

    def on_connect_fail(self, client: mqtt.Client, userdata: Any) -> None:
        if not self._said_unreachable:
            self._said_unreachable = True
            _note(f"MQTT: cannot reach {self.settings.where} yet; retrying; "
                  + unreachable_hint(self.settings))

    def on_disconnect(self, client: mqtt.Client, userdata: Any, flags: Any,
                      reason_code: Any, properties: Any) -> None:
        _note(f"MQTT: lost the broker ({reason_code}); reconnecting")

    def on_message(self, client: mqtt.Client, userdata: Any, msg: mqtt.MQTTMessage) -> None:
        """Any message is taken or ignored and counted: this is paho's only thread, and an
        exception out of it would stop every later update."""
        self.messages += 1
        try:
            self._take(msg.topic, bytes(msg.payload))
        except (ValueError, UnicodeDecodeError) as exc:
            self._ignore(msg.topic, str(exc))
        except Exception as exc:  # noqa: BLE001 - a bug must not stop the dashboard
            self._ignore(msg.topic, f"{type(exc).__name__}: {exc}")

    def _take(self, topic: str, payload: bytes) -> None:
        parts = topic.split("/")
        if len(parts) < 3 or parts[0] != BASE_TOPIC:
            return
        site = parts[1]
        if not payload:  # a retained topic cleared (--forget): the site is gone
            if parts[2:] == ["availability"]:
                self.view.forget_site(site)
            return
        if parts[2:] not in (["availability"], ["layout"]) and (len(parts) != 4
                                                                 or parts[3] != "state"):
            return
        if not site_ok(site):
            raise ValueError("not a site name host.infer --site accepts")
        if parts[2] == "availability":
            value = payload.decode()
            if value not in (ONLINE, OFFLINE):
                raise ValueError(f"availability is {ONLINE!r} or {OFFLINE!r}")
            self.view.update_availability(site, value)
        elif parts[2] == "layout":
            self.view.update_layout(site, self.json.parse_object(payload))
        else:
            state = self.json.parse_object(payload)
            target = state.get("target")
            if type(target) is not int or not 0 <= target <= 0xFFFF or parts[2] != str(target):
                raise ValueError("'target' is not the topic's node id (0-65535)")
            self.view.update_state(site, state)
        self.sites.add(site)

    def _ignore(self, topic: str, why: str) -> None:
        self.malformed += 1
        if len(self._warned) < 100 and topic not in self._warned:  # bounded: a flood of topics
            self._warned.add(topic)
            _note(f"ignored a malformed message on {topic[:200]!r}: {why[:200]}")


RETAINED_WAIT_S = 2.0  # how long --forget listens for the retained messages to clear


def forget(settings: BrokerSettings, sites: list[str]) -> int:
    """Empty retained messages over every retained topic of `sites`: theirs under
    BASE_TOPIC, and the discovery configs whose state topic is one of theirs."""
    client = make_mqtt_client(settings, client_id="")
    retained: dict[str, str] = {}  # topic -> the site it belongs to

    def site_of(topic: str) -> str | None:
        parts = topic.split("/")
        return parts[1] if len(parts) > 2 and parts[0] == BASE_TOPIC and parts[1] in sites \
            else None

    def on_message(client: mqtt.Client, userdata: Any, msg: mqtt.MQTTMessage) -> None:
        if not msg.retain or not msg.payload:
            return
        site = site_of(msg.topic)
        if site is None and msg.topic.startswith("homeassistant/"):
            try:
                site = site_of(str(json.loads(msg.payload).get("state_topic", "")))
            except (ValueError, AttributeError):
                return
        if site is not None:
            retained[msg.topic] = site

    def on_connect(client: mqtt.Client, *_: Any) -> None:
        client.subscribe([(f"{BASE_TOPIC}/#", 1), ("homeassistant/#", 1)])

    client.on_message = on_message
    client.on_connect = on_connect
    try:
        client.connect(settings.host, settings.port, keepalive=10)
    except OSError as exc:
        raise MqttError(f"--mqtt {settings.where}: {exc.strerror or exc}; "
                        + unreachable_hint(settings)) from None
    client.loop_start()
    time.sleep(RETAINED_WAIT_S)
    for topic in sorted(retained):
        client.publish(topic, b"", qos=1, retain=True).wait_for_publish(5)
    client.disconnect()
    client.loop_stop()
    for site in sites:
        mine = sum(owner == site for owner in retained.values())
        _note(f"forgot site {site}: cleared {mine} retained topics")
    if not retained:
        raise MqttError(f"--forget {', '.join(sites)}: the broker retains nothing for that "
                        "site (the names are as --site gave them)")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.forget:
        return forget(broker_from_args(args, _note), args.forget)
    # a bad broker URL or listen address raises MqttError / WebError: one line (run_tool)
    settings = broker_from_args(args, _note)
    host, port = parse_listen(args.web)
    client = make_mqtt_client(settings, client_id="")
    view = LiveView(host, port, title="wifi-distance dashboard")
    view.start()
    relay = Relay(view, args.topic, settings)
    client.on_connect = relay.on_connect
    client.on_disconnect = relay.on_disconnect
    client.on_connect_fail = relay.on_connect_fail
    client.on_message = relay.on_message
    _note(f"web view: {view.url}")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        client.connect_async(settings.host, settings.port, keepalive=10)
        client.loop_start()
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        client.disconnect()
        client.loop_stop()
        view.close()
    _note(f"stopped: {relay.messages} messages from {len(relay.sites)} sites "
          f"({relay.malformed} malformed, ignored; {relay.json.non_finite} non-finite "
          f"numbers dropped; {view.dropped_updates} updates past the page's limits)")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_tool(TOOL, lambda: run(args))


if __name__ == "__main__":
    sys.exit(main())
