"""host.infer --heading-from mqtt against a real Mosquitto: a robot's odometry heading on
wifi-distance/<site>/<target>/heading reaches the target's state, bad messages are
counted and skipped, and a heading that stops coming is reported as too old, not used."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import paho.mqtt.client as mqtt
import pytest
from paho.mqtt.enums import CallbackAPIVersion
from support.live import MOSQUITTO, MOSQUITTO_SUB, Broker, Subscriber, Tool, wait_for

pytestmark = pytest.mark.slow  # a real Mosquitto broker

needs_mosquitto = pytest.mark.skipif(MOSQUITTO is None or MOSQUITTO_SUB is None,
                                     reason="mosquitto / mosquitto_sub not installed")


def _headings(sub: Subscriber) -> list[dict | None]:
    return [json.loads(p).get("heading") for _, _, _, p in sub.on("wifi-distance/lab/0/state")]


@needs_mosquitto
def test_odometry_heading_over_mqtt_reaches_the_state(tmp_path: Path) -> None:
    broker = Broker(tmp_path)
    broker.start()
    sub = Subscriber(broker.port, "wifi-distance/lab/0/state")
    infer = Tool("host.infer", "--quiet", "--mqtt", broker.url, "--site", "lab",
                 "--mqtt-rate", "4", "--heading-from", "mqtt", "--heading-max-age", "1")
    robot = mqtt.Client(CallbackAPIVersion.VERSION2, client_id="robot-odometry")
    stop = threading.Event()
    try:
        wait_for(lambda: "heading: subscribed to wifi-distance/lab/+/heading" in infer.stderr,
                 60, "the heading subscription")
        robot.connect("127.0.0.1", broker.port)
        robot.loop_start()
        robot.publish("wifi-distance/lab/0/heading", '"north"').wait_for_publish(5)
        robot.publish("wifi-distance/lab/robot/heading", "12").wait_for_publish(5)

        def odometry() -> None:  # 10 Hz, turning at 5 deg/s, Unix time stamped
            k = 0
            while not stop.is_set():
                payload = {"heading_deg": 100.0 + 0.5 * k, "t_unix": time.time()}
                robot.publish("wifi-distance/lab/0/heading", json.dumps(payload))
                k += 1
                time.sleep(0.1)

        sender = threading.Thread(target=odometry, daemon=True)
        sender.start()
        fresh = wait_for(lambda: [h for h in _headings(sub) if h and h["fresh"]], 60,
                         "a state with a fresh heading")[-1]
        assert fresh["source"] == "mqtt" and fresh["age_s"] < 0.5
        assert 100.0 <= fresh["deg"] < 200.0
        wait_for(lambda: "heading: target 0: heading " in infer.stderr and
                 "from mqtt" in infer.stderr, 10, "the note that the heading is used")
        stop.set()
        sender.join(5)
        stale = wait_for(lambda: [h for h in _headings(sub)[-3:] if h and not h["fresh"]], 10,
                         "a state whose heading is too old")[-1]
        assert stale["deg"] is None and stale["age_s"] > 1.0 and stale["source"] == "mqtt"
        wait_for(lambda: "s old > limit 1 s: not used" in infer.stderr, 10,
                 "the note that the heading is too old")
        assert infer.interrupt() == 0
        summary = [line for line in infer.lines
                   if line.startswith("# heading:") and "gyro HEADING frames" in line]
        assert summary and "heading input wifi-distance/lab/+/heading:" in summary[0]
        assert "2 rejected" in summary[0], summary[0]
        assert "Traceback" not in infer.stderr
    finally:
        stop.set()
        robot.loop_stop()
        infer.kill()
        sub.close()
        broker.stop()
