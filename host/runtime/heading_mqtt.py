"""A robot's heading from MQTT: `wifi-distance/<site>/<target>/heading`.

Payload: a JSON object `{"heading_deg": 93.5}` with an optional `"t_unix"` (the
measurement's Unix time, which makes the heading older by however long ago that was),
or a bare JSON number (the heading in degrees). `<target>` is the target's node id as
host.infer numbers it (k * 256 + id on the k-th extra port). Each heading is stamped on
the tick clock when it arrives; a bad topic or payload is counted and skipped. paho's
own thread receives and reconnects; the tick only reads the newest value per target.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable

import paho.mqtt.client as mqtt
from paho.mqtt.properties import Properties
from paho.mqtt.reasoncodes import ReasonCode

from host.core.defaults import HEADING_MAX_AGE_S
from host.link.heading_input import (
    HeadingFix,
    HeadingRecord,
    HeadingStore,
    LiveCounters,
    arrival_time,
    count_rejected,
    live_summary,
    parse_heading_object,
)
from host.runtime.inbound import InboundJson
from host.runtime.mqtt import BASE_TOPIC, BrokerSettings, MqttError, make_client

SOURCE_MQTT = "mqtt"


def heading_topic(site: str, target: int | str = "+") -> str:
    return f"{BASE_TOPIC}/{site}/{target}/heading"


class MqttHeadings:
    """Subscribes to every target's heading topic of a site; `latest` as HeadingStore's."""

    name = SOURCE_MQTT

    def __init__(self, settings: BrokerSettings, site: str, clock: Callable[[], float],
                 note: Callable[[str], None], max_age_s: float = HEADING_MAX_AGE_S,
                 unix_clock: Callable[[], float] = time.time) -> None:
        self.settings = settings
        self.topic = heading_topic(site)
        self.store = HeadingStore(SOURCE_MQTT, max_age_s)
        self.counters = LiveCounters()
        self._clock = clock
        self._unix = unix_clock
        self._note = note
        self._subscribed_once = False
        self.client = make_client(settings, f"wifi-distance-heading-{site}-{os.getpid()}")
        self.client.on_connect = self._on_connect
        self.client.on_message = self._on_message
        self.client.on_subscribe = self._on_subscribe
        self._json = InboundJson()

    def start(self) -> None:
        try:
            self.client.connect_async(self.settings.host, self.settings.port, keepalive=10)
        except (OSError, ValueError) as exc:
            raise MqttError(f"--mqtt {self.settings.where}: {exc}") from None
        self.client.loop_start()

    def latest(self, target: int, now: float) -> HeadingFix:
        return self.store.latest(target, now)

    # --- paho's thread ------------------------------------------------------------------

    def _on_connect(self, client: mqtt.Client, userdata: object, flags: object,
                    reason_code: object, properties: object) -> None:
        if getattr(reason_code, "is_failure", False):
            return  # paho retries; the publishing side says so when --mqtt publishes too
        client.subscribe(self.topic, qos=0)  # again on every reconnect: a clean session

    def _on_subscribe(self, client: mqtt.Client, userdata: object, mid: int,
                      reason_codes: list[ReasonCode], properties: Properties | None) -> None:
        # Said on the broker's SUBACK, not on sending SUBSCRIBE: only from here on is a
        # published heading sure to reach us (a robot that waits for this line loses none).
        if any(code.is_failure for code in reason_codes):
            self._note(f"heading: the broker refused the subscription to {self.topic}")
            return
        if not self._subscribed_once:
            self._subscribed_once = True
            self._note(f"heading: subscribed to {self.topic} on {self.settings.where}")

    def _on_message(self, client: mqtt.Client, userdata: object,
                    message: mqtt.MQTTMessage) -> None:
        where = f"mqtt {message.topic}"
        parts = message.topic.split("/")
        if len(parts) != 4 or not parts[2].isdigit():
            count_rejected(self.counters, f"{where}: the target must be a node id")
            return
        try:
            obj = self._json.parse(bytes(message.payload))  # bounded: size, depth, NaN
            if isinstance(obj, (int, float)) and not isinstance(obj, bool):
                obj = {"heading_deg": obj}
            parsed = parse_heading_object(obj, target=int(parts[2]))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError, ValueError) as exc:
            count_rejected(self.counters, f"{where}: {exc}")
            return
        t = arrival_time(parsed, self._clock(), self._unix())
        self.store.put(HeadingRecord(t, parsed.target, parsed.heading_deg))
        self.counters.accepted += 1

    def summary(self) -> str:
        return live_summary(self.topic, self.counters)

    def close(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()
