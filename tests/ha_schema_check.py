"""Run by Home Assistant's own Python (a separate venv with the `homeassistant` package,
which pins its own aiohttp and cannot share ours): validates what host.infer publishes
with Home Assistant's schemas and prints what they made of it, as JSON.

stdin: {"discovery": [config, ...], "room": [payload text, ...], "yaml": "..."}
stdout: {"discovery": [{"ok": bool, "error": str, "kept": [key, ...],
                        "device": [key, ...]}, ...],
         "room": [{"ok": bool, "error": str, "id": str, "distance": float}, ...],
         "yaml": [{"platform": str, "ok": bool, "error": str}, ...],
         "version": HA version}
"""

from __future__ import annotations

import json
import sys

import voluptuous as vol
import yaml
from homeassistant.components.mqtt.sensor import DISCOVERY_SCHEMA
from homeassistant.components.mqtt_room.sensor import MQTT_PAYLOAD
from homeassistant.components.mqtt_room.sensor import PLATFORM_SCHEMA as ROOM_SCHEMA
from homeassistant.const import __version__


def _discovery(config: dict) -> dict:
    try:
        valid = DISCOVERY_SCHEMA(config)
    except vol.Invalid as exc:
        return {"ok": False, "error": str(exc), "kept": [], "device": []}
    # REMOVE_EXTRA: a key this version does not know is dropped, not refused
    return {"ok": True, "error": "", "kept": sorted(valid),
            "device": sorted(valid.get("device", {}))}


def _room(payload: str) -> dict:
    try:
        data = MQTT_PAYLOAD(payload)
    except vol.Invalid as exc:
        return {"ok": False, "error": str(exc)}
    return {"ok": True, "error": "", "id": data["id"], "distance": data["distance"]}


def _yaml(text: str) -> list[dict]:
    out = []
    for entry in (yaml.safe_load(text) or {}).get("sensor", []):
        try:
            if entry.get("platform") == "mqtt_room":
                ROOM_SCHEMA(entry)
            out.append({"platform": entry.get("platform"), "ok": True, "error": ""})
        except vol.Invalid as exc:
            out.append({"platform": entry.get("platform"), "ok": False, "error": str(exc)})
    return out


def main() -> None:
    job = json.load(sys.stdin)
    json.dump({"discovery": [_discovery(c) for c in job.get("discovery", [])],
               "room": [_room(p) for p in job.get("room", [])],
               "yaml": _yaml(job.get("yaml", "")), "version": __version__}, sys.stdout)


if __name__ == "__main__":
    main()
