"""host.infer --mqtt against a real Mosquitto, seen by a real mosquitto_sub.

The acceptance runs of issue 15: discovery config retained, state at the configured
rate, the last will when the publisher is killed, and a broker outage survived with
the tick on time. The 10 s outage of the issue is `python -m host.bench mqtt`; the
test's outage is 3 s, long enough for paho to fail reconnect attempts and back off.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from support.live import MOSQUITTO, MOSQUITTO_SUB, Broker, Subscriber, Tool, wait_for

from host.infer.__main__ import main as infer_main
from host.runtime.mqtt import (
    MqttError,
    Publisher,
    check_site,
    discovery_messages,
    parse_broker_url,
)
from host.runtime.state import central_interval

pytestmark = pytest.mark.slow  # a real Mosquitto broker

needs_mosquitto = pytest.mark.skipif(MOSQUITTO is None or MOSQUITTO_SUB is None,
                                     reason="mosquitto / mosquitto_sub not installed")
OPENSSL = shutil.which("openssl")
MOSQUITTO_PASSWD = shutil.which("mosquitto_passwd")


@pytest.fixture
def broker(tmp_path: Path):
    b = Broker(tmp_path)
    b.start()
    yield b
    b.stop()


def _states(sub: Subscriber, topic: str) -> list[tuple[float, dict]]:
    return [(t, json.loads(p)) for t, _, _, p in sub.on(topic)]


@needs_mosquitto
def test_discovery_state_rate_and_last_will(broker: Broker) -> None:
    sub = Subscriber(broker.port, "wifi-distance/#")
    infer = Tool("host.infer", "--quiet", "--mqtt", broker.url, "--site", "lab",
                 "--mqtt-rate", "4", "--mqtt-raw", "--interval", "0.9", "--web", "0")
    try:
        state_topic = "wifi-distance/lab/0/state"
        wait_for(lambda: len([s for _, s in _states(sub, state_topic) if s["status"] == "ok"])
                 >= 12, 90, "12 ok states")
        # A client that connects now gets the retained discovery config and availability.
        late = subprocess.run([MOSQUITTO_SUB, "-p", str(broker.port), "-F", "%r %t %p",
                               "-t", "homeassistant/#", "-t", "wifi-distance/lab/availability",
                               "-W", "3", "-C", "3"], capture_output=True, text=True, timeout=10)
        retained = {line.split(" ", 2)[1]: (line[0] == "1", line.split(" ", 2)[2])
                    for line in late.stdout.splitlines()}
        distance_topic = "homeassistant/sensor/wifi_distance_lab_0/distance/config"
        assert retained[distance_topic][0] and retained["wifi-distance/lab/availability"] == (
            True, "online")
        config = json.loads(retained[distance_topic][1])
        assert config["state_topic"] == state_topic
        assert config["availability_topic"] == "wifi-distance/lab/availability"
        assert config["device_class"] == "distance" and config["unit_of_measurement"] == "m"
        assert config["device"]["identifiers"] == ["wifi_distance_lab_0"]
        assert config["default_entity_id"] == "sensor.wifi_distance_lab_0_distance"
        assert config["object_id"] == "wifi_distance_lab_0_distance"  # HA before 2025.10
        assert config["device"]["suggested_area"] == "lab"
        page = infer.web_url()  # --web: Home Assistant's link to the device's page
        assert config["device"]["configuration_url"] == page
        assert config["json_attributes_topic"] == "wifi-distance/lab/0/attributes"
        status = json.loads(retained["homeassistant/sensor/wifi_distance_lab_0/status/config"][1])
        assert status["options"] == ["ok", "degraded", "no-estimate", "implausible"]
        # About 4 states a second (the replay's ticks come at 20 Hz).
        times = [t for t, s in _states(sub, state_topic) if s["status"] == "ok"]
        rate = (len(times) - 1) / (times[-1] - times[0])
        assert 3.0 <= rate <= 5.0, rate
        raw = _states(sub, "wifi-distance/lab/0/raw")  # opt-in: every 50 ms tick
        raw_rate = (len(raw) - 1) / (raw[-1][0] - raw[0][0])
        assert 15.0 <= raw_rate <= 22.0, raw_rate
        assert set(raw[-1][1]["rssi_dbm"]) == {"0", "1", "2", "3", "4"}
        assert all(-100 < v < 0 for v in raw[-1][1]["rssi_dbm"].values())
        first = _states(sub, state_topic)[0][1]
        assert first["status"] == "no-estimate" and "filling the window" in first["reason"]
        assert first["distance_m"] is None and first["interval_low_m"] is None
        last = _states(sub, state_topic)[-1][1]
        assert last["interval_low_m"] <= last["distance_m"] <= last["interval_high_m"]
        assert last["interval_level"] == 0.9 and 0 < last["probability"] <= 1
        assert set(last["node_ages_s"]) == {"0", "1", "2", "3", "4"}
        assert last["truth"]["distance_m"] > 0 and last["mae_count"] > 0
        assert last["running_constant_mae_m"] > 0
        # Home Assistant's mqtt_room message, from the same state stream
        rooms = _states(sub, "wifi-distance/rooms/wifi-distance-target-0/lab")
        assert rooms and set(rooms[-1][1]) == {"id", "name", "distance", "status"}
        assert rooms[-1][1]["id"] == "wifi-distance-target-0"
        estimates = [s["distance_m"] for _, s in _states(sub, state_topic)
                     if s["distance_m"] is not None]
        assert [r["distance"] for _, r in rooms] == estimates[:len(rooms)]
        # the attributes: trimmed, and at a modest pace (the first state, then every 10 s)
        attributes = _states(sub, "wifi-distance/lab/0/attributes")
        span = _states(sub, state_topic)[-1][0] - _states(sub, state_topic)[0][0]
        assert 1 <= len(attributes) <= 1 + span / 10, (len(attributes), span)
        assert "time" not in attributes[0][1] and "interval_level" in attributes[0][1]
        assert "node_ages_s" not in attributes[-1][1]
        # Killed: no goodbye from the process, the broker's last will says offline.
        infer.kill()
        wait_for(lambda: sub.on("wifi-distance/lab/availability")[-1][3] == "offline", 10,
                 "availability offline")
    finally:
        infer.kill()
        sub.close()


@needs_mosquitto
def test_broker_outage_is_survived_and_the_tick_stays_on_time(broker: Broker) -> None:
    sub = Subscriber(broker.port, "wifi-distance/+/+/state")
    infer = Tool("host.infer", "--quiet", "--mqtt", broker.url, "--site", "lab",
                 "--mqtt-rate", "5")
    try:
        wait_for(lambda: len(sub.messages) >= 5, 90, "states before the outage")
        sub.close()
        broker.stop()
        time.sleep(3.0)
        broker.start()
        sub = Subscriber(broker.port, "wifi-distance/+/+/state")
        wait_for(lambda: len(sub.messages) >= 3, 20, "states after the broker came back")
        assert infer.interrupt() == 0
        # A clean exit sends no last will: host.infer says offline itself, retained.
        avail = subprocess.run([MOSQUITTO_SUB, "-p", str(broker.port), "-t",
                                "wifi-distance/lab/availability", "-C", "1", "-W", "3"],
                               capture_output=True, text=True, timeout=10)
        assert avail.stdout.strip() == "offline"
    finally:
        infer.kill()
        sub.close()
    err = infer.stderr
    assert "MQTT: lost mqtt://127.0.0.1" in err and "MQTT: reconnected" in err, err
    assert "1 disconnects" in err
    summary = infer.stdout  # the run's summary ends stdout
    m = re.search(r"tick time p50 ([\d.]+) ms, p99 ([\d.]+) ms .*; (\d+) late ticks", summary)
    assert m, summary
    assert float(m.group(2)) < 50.0  # the 20 Hz tick's period
    dropped = re.search(r"(\d+) dropped while the broker was away", err)
    assert dropped and int(dropped.group(1)) >= 10  # 3 s at 5 Hz went nowhere, counted


def test_bad_broker_url_or_site_is_one_line_and_exit_2(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    for args, needle in (
            (["--mqtt", "http://localhost"], "expected mqtt://"),
            (["--mqtt", "mqtt://localhost:99999"], "port"),
            (["--mqtt", "mqtt://localhost", "--site", "a/b"], "--site 'a/b'"),
            (["--mqtt", "mqtt://localhost", "--mqtt-ca", str(tmp_path / "no.pem")],
             "no.pem: no such file"),
            (["--web", "localhost:http"], "expected [HOST:]PORT")):
        assert infer_main(["--fast", "--quiet", *args]) == 2, args  # no exception either
        lines = capsys.readouterr().err.strip().splitlines()
        assert lines[-1].startswith("host.infer: error: ") and needle in lines[-1], lines


def test_parse_broker_url() -> None:
    s = parse_broker_url("mqtt://ann:p%40ss@broker.lab:1884")
    assert (s.host, s.port, s.username, s.password, s.tls) == ("broker.lab", 1884, "ann",
                                                                "p@ss", False)
    t = parse_broker_url("mqtts://broker.lab")
    assert t.tls and t.port == 8883
    with pytest.raises(MqttError):
        parse_broker_url("mqtt:///nohost")
    assert check_site("room-2.north") == "room-2.north"


def test_discovery_ids_are_safe_for_home_assistant() -> None:
    msgs = discovery_messages("room.2", 257, "lstm")
    assert [m[0] for m in msgs] == ["homeassistant/sensor/wifi_distance_room_2_257/distance/"
                                    "config",
                                    "homeassistant/sensor/wifi_distance_room_2_257/status/config"]
    assert all(retain and qos == 1 for _, _, qos, retain in msgs)
    assert json.loads(msgs[0][1])["state_topic"] == "wifi-distance/room.2/257/state"


def test_central_interval_holds_the_central_mass() -> None:
    edges = np.arange(6, dtype=np.float64)  # bins [0,1) ... [4,5)
    p = np.array([[0.0, 0.0, 1.0, 0.0, 0.0],  # all in [2, 3): 10% and 90% points inside it
                  [0.2, 0.2, 0.2, 0.2, 0.2],  # uniform over [0, 5): 0.5 and 4.5
                  [np.nan] * 5])
    low, high = central_interval(p, edges)
    assert low[:2].tolist() == pytest.approx([2.1, 0.5])
    assert high[:2].tolist() == pytest.approx([2.9, 4.5])
    assert np.isnan(low[2]) and np.isnan(high[2])


# docs/integration.md's bridge, less TLS and credentials (the same lines otherwise).
BRIDGE = """connection room-north-to-central
address 127.0.0.1:{port}
bridge_protocol_version mqttv311
remote_clientid bridge-room-north
cleansession false
restart_timeout 2 30
topic wifi-distance/# out 1
topic homeassistant/# out 1
"""


@needs_mosquitto
def test_room_broker_bridged_into_a_central_one(tmp_path: Path) -> None:
    central = Broker(tmp_path / "central")
    central.start()
    room = Broker(tmp_path / "room", extra=BRIDGE.format(port=central.port))
    room.start()
    sub = Subscriber(central.port, "wifi-distance/#", "homeassistant/#")
    infer = Tool("host.infer", "--quiet", "--mqtt", room.url, "--site", "north")
    try:
        wait_for(lambda: len(sub.on("wifi-distance/north/0/state")) >= 3, 90,
                 "the room's states at the central broker")
        assert sub.on("homeassistant/sensor/wifi_distance_north_0/distance/config")
        infer.kill()
        wait_for(lambda: sub.on("wifi-distance/north/availability")[-1][3] == "offline", 15,
                 "the room's last will at the central broker")
    finally:
        infer.kill()
        sub.close()
        room.stop()
        central.stop()


def _tls_files(directory: Path) -> dict[str, Path]:
    """A throw-away CA and a server certificate for 127.0.0.1 (openssl CLI)."""
    f = {name: directory / name for name in ("ca.key", "ca.crt", "server.key", "server.csr",
                                             "server.crt", "san.ext")}
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    f["san.ext"].write_text("subjectAltName=IP:127.0.0.1\n")
    for cmd in (["req", "-x509", *ec, "-keyout", f["ca.key"], "-out", f["ca.crt"],
                 "-subj", "/CN=wifi-distance test CA", "-days", "2"],
                ["req", *ec, "-keyout", f["server.key"], "-out", f["server.csr"],
                 "-subj", "/CN=127.0.0.1"],
                ["x509", "-req", "-in", f["server.csr"], "-CA", f["ca.crt"], "-CAkey",
                 f["ca.key"], "-CAcreateserial", "-out", f["server.crt"], "-days", "2",
                 "-extfile", f["san.ext"]]):
        subprocess.run([OPENSSL, *map(str, cmd)], check=True, capture_output=True, timeout=30)
    return f


@needs_mosquitto
@pytest.mark.skipif(OPENSSL is None or MOSQUITTO_PASSWD is None,
                    reason="openssl / mosquitto_passwd not installed")
def test_tls_with_credentials(tmp_path: Path) -> None:
    f = _tls_files(tmp_path)
    passwd = tmp_path / "passwd"
    subprocess.run([MOSQUITTO_PASSWD, "-b", "-c", str(passwd), "room", "s3cret"], check=True,
                   capture_output=True, timeout=10)
    broker = Broker(tmp_path / "broker", extra=(
        f"cafile {f['ca.crt']}\ncertfile {f['server.crt']}\nkeyfile {f['server.key']}\n"
        f"password_file {passwd}\n"))
    broker.config.write_text(broker.config.read_text().replace("allow_anonymous true",
                                                               "allow_anonymous false"))
    broker.start()
    sub = subprocess.Popen([MOSQUITTO_SUB, "-h", "127.0.0.1", "-p", str(broker.port),
                            "--cafile", str(f["ca.crt"]), "-u", "room", "-P", "s3cret",
                            "-t", "wifi-distance/tls/0/state", "-C", "2", "-W", "90"],
                           stdout=subprocess.PIPE, text=True)
    url = f"mqtts://room:s3cret@127.0.0.1:{broker.port}"
    infer = Tool("host.infer", "--quiet", "--mqtt", url, "--mqtt-ca", str(f["ca.crt"]),
                 "--site", "tls")
    wrong = Tool("host.infer", "--quiet", "--mqtt", url.replace("s3cret", "wrong"),
                 "--mqtt-ca", str(f["ca.crt"]), "--site", "tls-wrong")
    try:
        out, _ = sub.communicate(timeout=100)
        assert [json.loads(line)["site"] for line in out.splitlines()] == ["tls", "tls"]
        wait_for(lambda: "refused the connection" in wrong.stderr, 30, "a refused login")
    finally:
        infer.kill()
        wrong.kill()
        if sub.poll() is None:
            sub.kill()
        broker.stop()
    assert "MQTT: connected to mqtts://127.0.0.1:" in infer.stderr


def test_a_full_queue_drops_and_counts_without_blocking() -> None:
    """The tick thread's side alone. The worker is not started, so nothing ever empties
    the queue: a submit that waited for room would hang here for good."""
    pub = Publisher(parse_broker_url("mqtt://127.0.0.1:1"), "t", "wifi-distance/t/availability",
                    lambda: [], lambda _: None, queue_size=2)
    assert pub.submit(lambda: [], 3) and pub.submit(lambda: [], 3)
    assert not pub.submit(lambda: [], 5)
    assert pub.stats.dropped_queue_full == 5
