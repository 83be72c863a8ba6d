"""Estimates to an MQTT broker, with Home Assistant discovery (paho-mqtt 2.x).

Topics (BASE = "wifi-distance"; docs/integration.md has the payloads):
  BASE/<site>/availability          "online" / "offline", retained; the last will
  BASE/<site>/layout                the arena (WAP, reference nodes, model), retained
  BASE/<site>/<target>/state        JSON state (host.runtime.state), at --mqtt-rate Hz
  BASE/<site>/<target>/attributes   what Home Assistant keeps as attributes (the
                                    interval, probability, running MAE), every 10 s
  BASE/<site>/<target>/raw          opt-in (--mqtt-raw): every tick, latest RSSI per node
  BASE/rooms/<id>/<site>            {"id", "name", "distance"} for Home Assistant's
                                    mqtt_room (as ESPresense's espresense/devices/<id>/<room>)
  homeassistant/sensor/<node>/distance/config, .../status/config   retained discovery

The tick thread never waits on the network: `MqttSink.write` only decides whether a
state is due and puts one small job on a bounded queue (a full queue drops the job and
counts its messages). A worker thread turns jobs into JSON and hands them to paho,
whose own thread does the socket I/O and reconnects with back-off when the broker
goes away. While it is away, messages are dropped and counted, not buffered: a
stale distance is worth nothing. On every (re)connect the retained messages are
sent again, so a broker restarted without persistence gets them back.
"""

from __future__ import annotations

import json
import math
import os
import queue
import re
import ssl
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np
import paho.mqtt.client as mqtt
from paho.mqtt.enums import CallbackAPIVersion

from host.core.cli import package_version
from host.runtime.broker import (
    PASSWORD_ENV,
    ROOMS,
    BrokerSettings,
    MqttError,
    add_broker_arguments,
    broker_from_args,
    check_rate,
    check_site,
    parse_broker_url,
    redact,
    site_ok,
    unreachable_hint,
)
from host.runtime.output import NO_TRUTH, TruthColumns
from host.runtime.state import (
    STATE_STATUS,
    HeadingAt,
    PositionAt,
    RateGate,
    TruthSnapshot,
    target_states,
    truth_snapshot,
)
from host.runtime.tick_result import TickResult

# The broker settings (host.runtime.broker) are imported from here too.
__all__ = [
    "BASE_TOPIC", "BrokerSettings", "DEFAULT_QUEUE", "DEFAULT_RATE_HZ",
    "DISCOVERY_PREFIX", "Job", "Message", "MqttError", "MqttSink", "OFFLINE", "ONLINE",
    "PASSWORD_ENV", "PublishStats", "Publisher", "add_broker_arguments",
    "broker_from_args", "check_rate", "check_site", "discovery_messages", "make_client",
    "parse_broker_url", "redact", "site_ok", "unreachable_hint",
]

BASE_TOPIC = "wifi-distance"
DISCOVERY_PREFIX = "homeassistant"
DEFAULT_RATE_HZ = 2.0
DEFAULT_QUEUE = 256  # jobs (one per due tick), about two minutes of state at 2 Hz
# Home Assistant's recorder writes an entity's attributes whenever they change: at the
# state's 2 Hz that is a database row every half second per entity, so they have their
# own topic at a modest pace
ATTRIBUTES_PERIOD_S = 10.0
ATTRIBUTE_FIELDS = ("status", "reason", "interval_low_m", "interval_high_m",
                    "interval_level", "interval_method", "probability", "running_mae_m",
                    "running_constant_mae_m", "mae_count")
ONLINE, OFFLINE = "online", "offline"




def make_client(settings: BrokerSettings, client_id: str) -> mqtt.Client:
    """A paho client (callback API 2, MQTT 3.1.1) with credentials and TLS set."""
    client = mqtt.Client(CallbackAPIVersion.VERSION2, client_id=client_id,
                         protocol=mqtt.MQTTv311)
    if settings.username is not None:
        client.username_pw_set(settings.username, settings.password)
    if settings.tls:
        try:
            client.tls_set(ca_certs=str(settings.ca_file) if settings.ca_file else None,
                           certfile=str(settings.cert_file) if settings.cert_file else None,
                           keyfile=str(settings.key_file) if settings.key_file else None,
                           cert_reqs=ssl.CERT_REQUIRED)
        except (ssl.SSLError, ValueError) as exc:
            raise MqttError(f"TLS setup: {exc}") from None
        client.tls_insecure_set(settings.insecure)
    client.reconnect_delay_set(min_delay=1, max_delay=5)
    return client


Message = tuple[str, str, int, bool]  # topic, payload, qos, retain
Job = Callable[[], Iterable[Message]]


@dataclass
class PublishStats:
    published: int = 0
    dropped_queue_full: int = 0
    dropped_offline: int = 0
    connects: int = 0
    disconnects: int = 0


class Publisher:
    """A paho client on its own thread plus a worker draining a bounded job queue.

    `submit` never blocks. `retained` returns the messages to (re)send on every
    connect (availability, layout, discovery)."""

    def __init__(self, settings: BrokerSettings, client_id: str, will_topic: str,
                 retained: Callable[[], list[Message]], note: Callable[[str], None],
                 queue_size: int = DEFAULT_QUEUE) -> None:
        self.settings = settings
        self.stats = PublishStats()
        self.note = note
        self._retained = retained
        self._will_topic = will_topic
        self._jobs: queue.Queue[tuple[Job, int] | None] = queue.Queue(maxsize=queue_size)
        self._connected = threading.Event()
        self._lost_at: float | None = None
        self._dropped_at_loss = 0
        self.client = make_client(settings, client_id)
        self.client.will_set(will_topic, OFFLINE, qos=1, retain=True)
        self.client.on_connect = self._on_connect
        self.client.on_disconnect = self._on_disconnect
        self.client.on_connect_fail = self._on_connect_fail
        self._said_unreachable = False
        self._said_refused = False
        self._closing = False
        self._worker = threading.Thread(target=self._work, name="mqtt-publish", daemon=True)

    def start(self) -> None:
        try:
            self.client.connect_async(self.settings.host, self.settings.port, keepalive=10)
        except (OSError, ValueError) as exc:
            raise MqttError(f"--mqtt {self.settings.where}: {exc}") from None
        self.client.loop_start()
        self._worker.start()

    # --- paho's thread ------------------------------------------------------------------

    def _on_connect(self, client: mqtt.Client, userdata: object, flags: object,
                    reason_code: object, properties: object) -> None:
        if getattr(reason_code, "is_failure", False):
            if not self._said_refused:  # paho keeps trying; say it once
                self._said_refused = True
                self.note(f"MQTT: {self.settings.where} refused the connection: "
                          f"{reason_code}; retrying")
            return
        self._said_refused = False
        self.stats.connects += 1
        for topic, payload, qos, retain in self._retained():
            client.publish(topic, payload, qos=qos, retain=retain)
        if self._lost_at is None:
            self.note(f"MQTT: connected to {self.settings.where}")
        else:
            away = time.monotonic() - self._lost_at
            dropped = self.stats.dropped_offline - self._dropped_at_loss
            self.note(f"MQTT: reconnected to {self.settings.where} after {away:.1f} s; "
                      f"{dropped} messages dropped while it was away")
        self._connected.set()

    def _on_connect_fail(self, client: mqtt.Client, userdata: object) -> None:
        if not self._said_unreachable and self._lost_at is None:
            self._said_unreachable = True
            self.note(f"MQTT: cannot reach {self.settings.where} yet; retrying (estimates "
                      "are dropped, not held, until it answers); "
                      + unreachable_hint(self.settings))

    def _on_disconnect(self, client: mqtt.Client, userdata: object, flags: object,
                       reason_code: object, properties: object) -> None:
        if not self._connected.is_set():
            return  # a failed reconnect attempt: said once already
        self._connected.clear()
        if self._closing:
            return  # our own disconnect at the end
        self.stats.disconnects += 1
        self._lost_at = time.monotonic()
        self._dropped_at_loss = self.stats.dropped_offline
        self.note(f"MQTT: lost {self.settings.where} ({reason_code}); dropping messages "
                  "and reconnecting")

    # --- the tick thread ----------------------------------------------------------------

    def submit(self, job: Job, messages: int) -> bool:
        """Queue a job that will yield `messages` messages; False (counted) if full."""
        try:
            self._jobs.put_nowait((job, messages))
            return True
        except queue.Full:
            self.stats.dropped_queue_full += messages
            return False

    # --- the worker ---------------------------------------------------------------------

    def _work(self) -> None:
        while (entry := self._jobs.get()) is not None:
            job, count = entry
            if not self._connected.is_set():
                self.stats.dropped_offline += count
                continue
            for topic, payload, qos, retain in job():
                if not self._connected.is_set():
                    self.stats.dropped_offline += 1
                    continue
                info = self.client.publish(topic, payload, qos=qos, retain=retain)
                if info.rc == mqtt.MQTT_ERR_SUCCESS:
                    self.stats.published += 1
                else:
                    self.stats.dropped_offline += 1

    def close(self, timeout: float = 2.0) -> None:
        """Drain the queue, say "offline" (a clean exit sends no last will), disconnect."""
        self._closing = True
        if self._worker.is_alive():
            try:
                self._jobs.put(None, timeout=timeout)
            except queue.Full:
                pass
            self._worker.join(timeout)
        if self._connected.is_set():
            info = self.client.publish(self._will_topic, OFFLINE, qos=1, retain=True)
            try:
                info.wait_for_publish(timeout)
            except (RuntimeError, ValueError):
                pass
        self.client.disconnect()
        self.client.loop_stop()


def node_name(site: str, target: int) -> str:
    """Home Assistant's device id of one target at one site: wifi_distance_<site>_<target>."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", f"wifi_distance_{site}_{target}")


def room_device_id(target: int) -> str:
    """The id a target has in every site's room-presence message: one tag on one robot
    is one device to Home Assistant's mqtt_room, whichever room hears it."""
    return f"wifi-distance-target-{target}"


def room_topic(site: str, target: int, base: str = BASE_TOPIC) -> str:
    """mqtt_room subscribes to `<state_topic>/+` and takes the last level as the room."""
    return f"{base}/{ROOMS}/{room_device_id(target)}/{site}"


def room_message(state: dict[str, object], base: str = BASE_TOPIC) -> Message | None:
    """{"id", "name", "distance"} on the room topic, as ESPresense sends it; None without
    an estimate (mqtt_room then keeps the last room until its timeout)."""
    if state.get("distance_m") is None:
        return None
    site, target = str(state["site"]), int(state["target"])  # type: ignore[call-overload]
    payload = {"id": room_device_id(target), "name": f"WiFi distance target {target}",
               "distance": state["distance_m"], "status": state["status"]}
    return room_topic(site, target, base), json.dumps(payload), 0, False


def attributes_payload(state: dict[str, object]) -> str:
    """The fields a user graphs or automates on, without the always-changing rest."""
    return json.dumps({key: state.get(key) for key in ATTRIBUTE_FIELDS})


def discovery_messages(site: str, target: int, model_name: str,
                       prefix: str = DISCOVERY_PREFIX, base: str = BASE_TOPIC,
                       rate_hz: float = DEFAULT_RATE_HZ,
                       configuration_url: str | None = None) -> list[Message]:
    """Home Assistant discovery: one device per target, a distance and a status sensor.

    The sensors expire (become unavailable) after 30 s without a state, or three state
    periods at a rate below 0.1 Hz. The device's suggested area is the site; its
    configuration URL the live page, when host.infer serves one."""
    node = node_name(site, target)
    state = f"{base}/{site}/{target}/state"
    device = {"identifiers": [node], "name": f"WiFi distance {site} target {target}",
              "manufacturer": "wifi-distance", "model": model_name,
              "sw_version": package_version(), "suggested_area": site}
    if configuration_url is not None:
        device["configuration_url"] = configuration_url
    common = {"state_topic": state,
              "json_attributes_topic": f"{base}/{site}/{target}/attributes",
              "availability_topic": f"{base}/{site}/availability",
              "payload_available": ONLINE, "payload_not_available": OFFLINE,
              "expire_after": max(30, math.ceil(3.0 / rate_hz)), "device": device,
              "origin": {"name": "wifi-distance", "sw_version": package_version()}}
    # the entity id: `default_entity_id` from Home Assistant 2025.10 on, `object_id`
    # (deprecated there, the only one before) for every older one
    distance = {**common, "name": "Distance", "unique_id": f"{node}_distance",
                "object_id": f"{node}_distance",
                "default_entity_id": f"sensor.{node}_distance", "device_class": "distance",
                "state_class": "measurement", "unit_of_measurement": "m",
                "suggested_display_precision": 2,
                # None (no estimate) renders "None", which HA shows as unknown
                "value_template": "{{ value_json.distance_m }}"}
    status = {**common, "name": "Status", "unique_id": f"{node}_status",
              "object_id": f"{node}_status",
              "default_entity_id": f"sensor.{node}_status", "device_class": "enum",
              "options": list(STATE_STATUS), "icon": "mdi:map-marker-distance",
              "value_template": "{{ value_json.status }}"}
    return [(f"{prefix}/sensor/{node}/{name}/config", json.dumps(config), 1, True)
            for name, config in (("distance", distance), ("status", status))]


class MqttSink:
    """An output of host.infer (write/close like the EstimateWriters): states to MQTT."""

    def __init__(self, settings: BrokerSettings, site: str, edges: list[float],
                 model_name: str, layout: dict[str, object], note: Callable[[str], None],
                 rate_hz: float = DEFAULT_RATE_HZ, raw: bool = False,
                 truth_position: PositionAt | None = None,
                 truth_heading: HeadingAt | None = None,
                 queue_size: int = DEFAULT_QUEUE, configuration_url: str | None = None
                 ) -> None:
        check_rate(rate_hz)
        self.site = check_site(site)
        self.edges = np.asarray(edges, dtype=np.float64)
        self.model_name = model_name
        self._gate = RateGate(rate_hz)
        self.rate_hz = rate_hz
        self.raw = raw
        self.truth_position = truth_position
        self.truth_heading = truth_heading
        self._layout = json.dumps(layout)
        self._targets: list[int] = []
        self.configuration_url = configuration_url
        self._attributes_due: dict[int, float] = {}  # target -> monotonic time (worker)
        self._lock = threading.Lock()
        self.availability = f"{BASE_TOPIC}/{site}/availability"
        self.publisher = Publisher(settings, f"wifi-distance-{site}-{os.getpid()}",
                                   self.availability, self._retained, note, queue_size)
        self.publisher.start()

    def _retained(self) -> list[Message]:
        with self._lock:
            targets = list(self._targets)
        messages: list[Message] = [(self.availability, ONLINE, 1, True),
                                   (f"{BASE_TOPIC}/{self.site}/layout", self._layout, 1, True)]
        for target in targets:
            messages += self._discovery(target)
        return messages

    def _discovery(self, target: int) -> list[Message]:
        return discovery_messages(self.site, target, self.model_name, rate_hz=self.rate_hz,
                                  configuration_url=self.configuration_url)

    def write(self, result: TickResult, truth: TruthColumns = NO_TRUTH) -> None:
        new = [t for t in result.target_ids.tolist() if t not in self._targets]
        if new:
            with self._lock:
                self._targets += new
            self.publisher.submit(lambda: [m for t in new for m in self._discovery(t)],
                                  2 * len(new))
        if self.raw:
            self.publisher.submit(lambda: self._raw_messages(result), len(result))
        if not self._gate.due():
            return
        snapshot = truth_snapshot(truth, result.t_s, self.truth_position, self.truth_heading)
        self.publisher.submit(lambda: self._state_messages(result, snapshot), 2 * len(result))

    def _state_messages(self, result: TickResult, truth: TruthSnapshot) -> Iterator[Message]:
        """Each target's state and room-presence message; its attributes when due."""
        now = time.monotonic()
        for state in target_states(result, self.edges, self.site, truth):
            target = int(state["target"])  # type: ignore[call-overload]
            yield (f"{BASE_TOPIC}/{self.site}/{target}/state", json.dumps(state), 0, False)
            room = room_message(state)
            if room is not None:
                yield room
            if now >= self._attributes_due.get(target, 0.0):
                self._attributes_due[target] = now + ATTRIBUTES_PERIOD_S
                yield (f"{BASE_TOPIC}/{self.site}/{target}/attributes",
                       attributes_payload(state), 0, False)

    def _raw_messages(self, result: TickResult) -> Iterator[Message]:
        labels = list(result.node_labels)
        for row, target in enumerate(result.target_ids.tolist()):
            keys = [str(target) if label == "target" else label for label in labels]
            rssi = result.rssi_dbm[row].tolist() if result.rssi_dbm is not None else []
            payload = {"t_s": round(result.t_s, 3),
                       "rssi_dbm": {k: (round(v, 1) if v == v else None)
                                    for k, v in zip(keys, rssi, strict=False)},
                       "age_s": {k: (round(v, 3) if v == v and v != float("inf") else None)
                                 for k, v in zip(keys, result.ages_s[row].tolist(),
                                                 strict=True)}}
            yield (f"{BASE_TOPIC}/{self.site}/{target}/raw", json.dumps(payload), 0, False)

    def summary(self) -> str:
        s = self.publisher.stats
        return (f"MQTT {self.publisher.settings.where} site {self.site}: {s.published} "
                f"messages published, {s.dropped_queue_full} dropped (queue full), "
                f"{s.dropped_offline} dropped while the broker was away, "
                f"{s.disconnects} disconnects")

    def close(self) -> None:
        self.publisher.close()
