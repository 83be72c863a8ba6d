"""The firmware's build configuration, checked without PlatformIO or hardware:
platformio.ini's environments, the defaults header, the secrets guard and the
monitor filter."""

from __future__ import annotations

import configparser
import re
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

from host.link.rawlog import read_raw_log, serial_bytes

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
ROLE_ENVS = ["target_node", "ref_node_1", "ref_node_2", "ref_node_3", "ref_node_4",
             "coordinator", "wap"]


@pytest.fixture(scope="module")
def ini() -> configparser.ConfigParser:
    config = configparser.ConfigParser(interpolation=None)
    config.read(ROOT / "platformio.ini")
    return config


def resolved(ini: configparser.ConfigParser, section: str, option: str) -> str | None:
    """An option as PlatformIO's `extends` chain resolves it."""
    while section:
        if ini.has_option(section, option):
            return ini.get(section, option)
        section = ini.get(section, "extends", fallback="")
        section = section if section in ini else f"env:{section}" if section else ""
    return None


def test_every_role_has_an_env_and_native_is_not_default(ini):
    defaults = [e.strip() for e in ini.get("platformio", "default_envs").split(",")]
    assert defaults == ROLE_ENVS
    assert "env:native" in ini and "native" not in defaults
    assert ini.get("platformio", "extra_configs") == "platformio_override.ini"
    assert "platformio_override.ini" in (ROOT / ".gitignore").read_text()


@pytest.mark.parametrize("env", ROLE_ENVS + ["target_node_ota", "target_node_gyro"])
def test_envs_extend_common_and_pick_their_sources(ini, env):
    section = f"env:{env}"
    assert resolved(ini, section, "platform") == "espressif8266"
    assert resolved(ini, section, "framework") == "arduino"
    src = resolved(ini, section, "build_src_filter")
    folder = re.fullmatch(r"\+<(\w+)/>", src).group(1)
    assert (FIRMWARE / "src" / folder / "main.cpp").is_file()
    flags = resolved(ini, section, "build_flags")
    if folder == "node":
        node_id = int(re.search(r"-DNODE_ID=(\d+)", flags).group(1))
        assert node_id == (int(env[-1]) if env.startswith("ref_node_") else 0)


def test_ota_variant_uses_espota(ini):
    assert ini.get("env:target_node_ota", "upload_protocol") == "espota"
    assert "-DWITH_OTA=1" in ini.get("env:target_node_ota", "build_flags")


def test_every_tunable_is_an_ifndef_default():
    text = (FIRMWARE / "include" / "defaults.h").read_text()
    defines = re.findall(r"^#define (\w+)", text, flags=re.M)
    assert len(defines) >= 15
    for name in defines:
        assert name.startswith("DEFAULT_")
        assert f"#ifndef {name}\n#define {name}" in text


def test_missing_secrets_stop_the_build_with_instructions(tmp_path):
    guard = FIRMWARE / "include" / "require_secrets.h"
    src = tmp_path / "use.cpp"
    src.write_text('#include "require_secrets.h"\n')
    missing = subprocess.run(["g++", "-fsyntax-only", f"-I{guard.parent}", str(src)],
                             capture_output=True, text=True)
    assert missing.returncode != 0
    assert "copy firmware/include/secrets.example.h to firmware/include/secrets.h" in \
        missing.stderr
    # With secrets.h (here a copy of the example) next to the guard, the example
    # values are refused, unless the build says it is a bench test.
    include = tmp_path / "include"
    include.mkdir()
    shutil.copy(guard, include)
    shutil.copy(guard.parent / "secrets.example.h", include / "secrets.h")
    example = subprocess.run(["g++", "-fsyntax-only", f"-I{include}", str(src)],
                             capture_output=True, text=True)
    assert example.returncode != 0 and "still the example" in example.stderr
    ok = subprocess.run(["g++", "-fsyntax-only", f"-I{include}", "-DRSSI_BENCH_SECRETS=1",
                         str(src)], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr


def test_monitor_filter_prints_decoded_frames(monkeypatch):
    # Stand in for PlatformIO's base class; the filter itself is the real file.
    public = types.ModuleType("platformio.public")

    class Base:
        def __init__(self, *args, **kwargs) -> None:
            pass

    public.DeviceMonitorFilterBase = Base
    monkeypatch.setitem(sys.modules, "platformio", types.ModuleType("platformio"))
    monkeypatch.setitem(sys.modules, "platformio.public", public)
    namespace: dict = {"__file__": str(FIRMWARE / "monitor" / "filter_rssilink.py")}
    exec(compile((FIRMWARE / "monitor" / "filter_rssilink.py").read_text(),
                 "filter_rssilink.py", "exec"), namespace)
    monitor = namespace["RssiLink"]()
    data = serial_bytes(read_raw_log(ROOT / "tests" / "data" / "coordinator_faults.raw"))
    text = data.decode("latin-1")  # monitor_encoding = latin-1
    out = "".join(monitor.rx(text[i:i + 100]) for i in range(0, len(text), 100))
    lines = out.splitlines()
    assert lines[0].startswith("READING") or lines[0].startswith("HELLO")
    assert sum(line.startswith("READING node=") for line in lines) > 3000
    assert any(line.startswith("STATUS up=") for line in lines)
    assert any("damaged frames so far" in line for line in lines)
