"""host.infer's Home Assistant payloads against Home Assistant's own schemas.

The `homeassistant` package pins its own aiohttp (and 80-odd other packages, 400 MB),
so it lives in a separate venv: `.venv-ha` (which make pytest makes with
`pip install homeassistant==2024.3.3`, the last line to install on Python 3.11), or
the Python named by $WIFI_DISTANCE_HA_PYTHON. tests/ha_schema_check.py runs there on
what host.runtime.mqtt builds here: the discovery configs through the MQTT sensor's
DISCOVERY_SCHEMA, the room-presence messages through mqtt_room's MQTT_PAYLOAD, and
the YAML example of docs/integration.md through mqtt_room's PLATFORM_SCHEMA."""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import pytest

from host.runtime.mqtt import (
    discovery_messages,
    room_device_id,
    room_message,
    room_topic,
)

ROOT = Path(__file__).resolve().parent.parent
HA_PYTHON = Path(os.environ.get("WIFI_DISTANCE_HA_PYTHON", ROOT / ".venv-ha/bin/python"))
needs_ha = pytest.mark.skipif(not HA_PYTHON.exists(),
                              reason=f"no Home Assistant venv at {HA_PYTHON} (.ci/run makes it)")


def _check(job: dict) -> dict:
    done = subprocess.run([str(HA_PYTHON), str(ROOT / "tests/ha_schema_check.py")],
                          input=json.dumps(job), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _docs_yaml() -> str:
    text = (ROOT / "docs/integration.md").read_text()
    blocks = re.findall(r"```yaml\n(.*?)```", text, re.S)
    assert blocks, "docs/integration.md has no YAML example"
    return blocks[0]


def _state(distance: float | None) -> dict:
    return {"site": "north", "target": 0, "status": "ok" if distance else "no-estimate",
            "distance_m": distance}


@needs_ha
@pytest.mark.slow  # Home Assistant's own Python, a few seconds to import
def test_discovery_and_room_presence_pass_home_assistants_schemas() -> None:
    configs = [json.loads(payload) for _, payload, _, _ in discovery_messages(
        "north", 0, "lstm", configuration_url="http://127.0.0.1:8080/")]
    room = room_message(_state(2.5))
    assert room is not None and room[0] == room_topic("north", 0)
    broken = {**configs[0], "expire_after": -5}  # the schema can refuse: not a rubber stamp
    got = _check({"discovery": [*configs, broken], "room": [room[1], '{"distance": 1}'],
                  "yaml": _docs_yaml()})
    distance, status, refused = got["discovery"]
    assert distance["ok"] and status["ok"], got
    assert not refused["ok"] and "expire_after" in refused["error"]
    # what a Home Assistant of this version keeps (it drops what it does not know):
    # object_id for the entity id (default_entity_id only counts from 2025.10 on)
    for kept in (distance["kept"], status["kept"]):
        assert {"object_id", "unique_id", "json_attributes_topic", "availability_topic",
                "expire_after", "device", "value_template"} <= set(kept), kept
    assert {"device_class", "state_class", "unit_of_measurement"} <= set(distance["kept"])
    assert {"suggested_area", "configuration_url", "identifiers"} <= set(distance["device"])
    assert got["room"][0] == {"ok": True, "error": "", "id": room_device_id(0),
                              "distance": 2.5}
    assert not got["room"][1]["ok"]  # no id: mqtt_room skips it
    assert got["yaml"] and all(e["ok"] for e in got["yaml"]), got["yaml"]
    assert any(e["platform"] == "mqtt_room" for e in got["yaml"])


def test_the_docs_room_example_subscribes_to_what_host_infer_publishes() -> None:
    """mqtt_room subscribes to `<state_topic>/+` and reads the room from the last level;
    the YAML in the docs must name the topic room_topic builds, for the id it sends."""
    text = _docs_yaml()
    state_topic = re.search(r"state_topic:\s*(\S+)", text).group(1)
    device_id = re.search(r"device_id:\s*(\S+)", text).group(1)
    topic = room_topic("north", 0)
    assert topic.rsplit("/", 1) == [state_topic, "north"]
    assert device_id == room_device_id(0) == json.loads(room_message(_state(1.0))[1])["id"]
    assert room_message(_state(None)) is None  # no estimate: no room claim
