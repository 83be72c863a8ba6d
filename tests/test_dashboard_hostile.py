"""host.dashboard survives any message: each hostile payload is ignored and counted (or
its non-finite numbers dropped), the next good message still shows, and the page's
snapshot stays strict JSON. The relay runs against a real LiveView (aiohttp on its own
thread); the last test is a real Mosquitto holding a retained 100 000-deep layout."""

from __future__ import annotations

import json
import threading
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import paho.mqtt.client as mqtt
import pytest
from support.live import MOSQUITTO, Broker, Tool, wait_for

from host.core.limits import DASHBOARD_MAX_PENDING, DASHBOARD_MAX_SITES, NODES_MAX
from host.dashboard.__main__ import Relay
from host.runtime.broker import BrokerSettings
from host.runtime.inbound import InboundJson, nesting_depth
from host.runtime.web import LiveView

needs_mosquitto = pytest.mark.skipif(MOSQUITTO is None, reason="mosquitto not installed")
GOOD = b'{"target": 0, "t_s": 1.5, "distance_m": 2.0, "status": "ok"}'


def _strict(text: str) -> object:
    def refuse(name: str) -> None:
        raise AssertionError(f"{name} in the page's JSON")
    return json.loads(text, parse_constant=refuse)


@pytest.fixture
def view() -> Iterator[LiveView]:
    v = LiveView("127.0.0.1", 0)
    v.start()
    yield v
    v.close()


def _settle(view: LiveView) -> None:
    done = threading.Event()
    view._call(done.set)
    assert done.wait(10)


def _message(topic: str, payload: bytes) -> mqtt.MQTTMessage:
    msg = mqtt.MQTTMessage(topic=topic.encode())
    msg.payload = payload
    return msg


def _snapshot(view: LiveView) -> dict:
    with urllib.request.urlopen(view.url + "state.json", timeout=10) as r:
        return _strict(r.read().decode())  # type: ignore[return-value]


DEEP = b'{"a": ' * 100_000 + b"1" + b"}" * 100_000
HOSTILE = [  # topic (under wifi-distance/), payload, malformed?, non-finite dropped
    ("lab/layout", DEEP, True, 0),
    ("lab/layout", b"[" * 50_000, True, 0),
    ("lab/layout", b'{"wap": NaN, "nodes": [], "max_distance_m": Infinity}', False, 2),
    ("lab/layout", b'{"x": 1e999, "y": -1e999}', False, 2),
    ("lab/layout", b"[1, 2]", True, 0),
    ("lab/layout", b"\xff\xfe{}", True, 0),
    ("lab/layout", b'{"s": "' + b"x" * 300_000 + b'"}', True, 0),  # 300 KB
    ("lab/0/state", b'{"target": 0, "distance_m": NaN}', False, 1),
    ("lab/0/state", b'{"target": "0"}', True, 0),
    ("lab/0/state", b'{"target": true}', True, 0),
    ("lab/0/state", b'{"target": 1e999}', True, 1),
    ("lab/7/state", GOOD, True, 0),  # the topic's id is not the payload's
    ("lab/0/state", b'{"target": 1' + b"0" * 5000 + b"}", True, 0),
    ("lab/0/state", b'{"distance_m": 1}', True, 0),
    ("lab/0/state", b"", False, 0),  # an empty message clears a retained topic: not malformed
    ("lab/availability", b"maybe", True, 0),
    ("lab/availability", b"\xff", True, 0),
    ("a b/layout", b"{}", True, 0),
    ("lab\n/layout", b"{}", True, 0),
    ("x" * 65 + "/layout", b"{}", True, 0),
    ("lab/0/state/extra", b"{", False, 0),  # not one of our topics: not looked at
    ("lab/0/raw", b"{", False, 0),
]


@pytest.mark.parametrize("topic, payload, malformed, non_finite", HOSTILE,
                         ids=[f"{i}:{h[0][:20]}" for i, h in enumerate(HOSTILE)])
def test_a_hostile_message_is_ignored_and_the_next_good_one_shows(
        view: LiveView, topic: str, payload: bytes, malformed: bool, non_finite: int) -> None:
    relay = Relay(view, "wifi-distance/#", BrokerSettings("127.0.0.1", 1883))
    relay.on_message(None, None, _message(f"wifi-distance/{topic}", payload))
    assert (relay.malformed, relay.json.non_finite) == (int(malformed), non_finite)
    relay.on_message(None, None, _message("wifi-distance/lab/0/state", GOOD))
    _settle(view)
    assert relay.malformed == int(malformed)
    assert _snapshot(view)["sites"]["lab"]["targets"]["0"]["distance_m"] == 2.0


def test_sites_targets_and_history_are_bounded(view: LiveView) -> None:
    relay = Relay(view, "wifi-distance/#", BrokerSettings("127.0.0.1", 1883))
    for i in range(DASHBOARD_MAX_SITES + 10):
        relay.on_message(None, None, _message(f"wifi-distance/s{i}/availability", b"online"))
    wide = {"target": 0, "rssi_dbm": {str(i): -50.0 for i in range(1000)}}
    relay.on_message(None, None, _message("wifi-distance/s0/0/state",
                                          json.dumps(wide).encode()))
    _settle(view)
    assert len(view.sites) == DASHBOARD_MAX_SITES and view.dropped_updates == 10
    assert len(view._history["s0"][-1][1]) == NODES_MAX


def test_a_flood_is_held_to_a_bounded_queue(view: LiveView) -> None:
    """The loop held up (a call waiting on an event), 3x the bound of updates arrive:
    the rest are dropped and counted, not queued."""
    release = threading.Event()
    view._call(release.wait)
    for _ in range(3 * DASHBOARD_MAX_PENDING):
        view.update_state("lab", {"target": 0, "t_s": 1.0})
    assert view._pending <= DASHBOARD_MAX_PENDING
    assert view.dropped_updates >= 2 * DASHBOARD_MAX_PENDING
    release.set()
    wait_for(lambda: view._pending == 0, 30, "the loop to catch up")
    _settle(view)  # and it takes updates again


@pytest.mark.parametrize("text, depth", [
    ("{}", 1), ('{"a": [1, {"b": []}]}', 4), ('"[[[["', 0), ('["\\"[[", [1]]', 2),
    ("1", 0), ("[" * 1000, 1000),
])
def test_nesting_depth(text: str, depth: int) -> None:
    assert nesting_depth(text) == depth


def test_inbound_bounds() -> None:
    parse = InboundJson(max_bytes=100, max_depth=3)
    assert parse.parse(b"[[[1]]]") == [[[1]]]
    with pytest.raises(ValueError, match="nested 4 deep"):
        parse.parse(b"[[[[1]]]]")
    with pytest.raises(ValueError, match="101 bytes"):
        parse.parse(b" " * 101)


@pytest.mark.slow
@needs_mosquitto
def test_a_retained_100000_deep_layout_does_not_stop_the_dashboard(tmp_path: Path) -> None:
    broker = Broker(tmp_path)
    broker.start()
    pub = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
    pub.connect("127.0.0.1", broker.port)
    pub.loop_start()
    dashboard = None
    try:
        pub.publish("wifi-distance/lab/layout", DEEP, qos=1, retain=True).wait_for_publish(10)
        dashboard = Tool("host.dashboard", "--mqtt", broker.url, "--web", "0")
        url = dashboard.web_url()
        wait_for(lambda: "ignored a malformed message on 'wifi-distance/lab/layout'"
                 in dashboard.stderr, 30, "the deep layout ignored")

        def shown() -> dict | None:
            pub.publish("wifi-distance/lab/0/state", GOOD, qos=1)
            with urllib.request.urlopen(url + "state.json", timeout=10) as r:
                return _strict(r.read().decode())["sites"].get("lab")  # type: ignore[union-attr]
        site = wait_for(shown, 30, "a state after the deep layout", every=0.3)
        assert site["targets"]["0"]["distance_m"] == 2.0
    finally:
        if dashboard is not None:
            dashboard.interrupt()
        pub.loop_stop()
        pub.disconnect()
        broker.stop()
    assert "Traceback" not in dashboard.stderr
    assert "1 malformed, ignored" in dashboard.stderr
