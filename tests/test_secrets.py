"""The MQTT password: given in a file or the environment (the URL form still works,
warned about), and never printed: every error, note and summary of host.infer and
host.dashboard is grepped for it, against a real Mosquitto that requires a login."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from support.live import MOSQUITTO, Broker, Tool, wait_for

from host.dashboard.__main__ import main as dashboard_main
from host.infer.__main__ import main as infer_main
from host.runtime.mqtt import PASSWORD_ENV, MqttError, broker_from_args, parse_broker_url, redact

SECRET = "s3cretPW9"
MOSQUITTO_PASSWD = shutil.which("mosquitto_passwd")
needs_login_broker = pytest.mark.skipif(MOSQUITTO is None or MOSQUITTO_PASSWD is None,
                                        reason="mosquitto / mosquitto_passwd not installed")

BAD_URLS = [  # each malformed in another way, each with the password in it
    f"mqtt://ha:{SECRET}@127.0.0.1:99999",
    f"mqtt://ha:{SECRET}@127.0.0.1:port",
    f"mqtt://ha:{SECRET}@127.0.0.1:0",
    f"mqtt://ha:{SECRET}@127.0.0.1/path",
    f"mqtt://ha:{SECRET}@127.0.0.1?query=1",
    f"mqtt://ha:{SECRET}@127.0.0.1#frag",
    f"http://ha:{SECRET}@127.0.0.1",
    f"ha:{SECRET}@127.0.0.1",
    f"mqtt://ha:{SECRET}@",
    f"mqtt://ha:{SECRET}@[::1",
    f"mqtt://ha:{SECRET}:more@127.0.0.1:1x",
]


@pytest.mark.parametrize("url", BAD_URLS)
def test_a_malformed_url_is_refused_without_its_password(url: str) -> None:
    with pytest.raises(MqttError) as caught:
        parse_broker_url(url)
    assert SECRET not in str(caught.value) and "***" in str(caught.value)


@pytest.mark.parametrize("url", BAD_URLS)
@pytest.mark.parametrize("tool", [infer_main, dashboard_main])
def test_the_tools_say_it_in_one_line_without_the_password(
        url: str, tool: object, capsys: pytest.CaptureFixture[str]) -> None:
    assert tool(["--mqtt", url, "--web", "0"]) == 2  # type: ignore[operator]
    out, err = capsys.readouterr()
    assert SECRET not in out + err
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert len(errors) == 1 and errors[0] == err.strip().splitlines()[-1]
    assert ": error: --mqtt '" in errors[0] and "Traceback" not in err


@pytest.mark.parametrize("url, shown", [
    (f"mqtt://ha:{SECRET}@broker:1883", "mqtt://ha:***@broker:1883"),
    (f"mqtt://h%40a:{SECRET}@broker", "mqtt://h%40a:***@broker"),
    ("mqtt://ha@broker", "mqtt://ha@broker"),
    ("mqtt://broker", "mqtt://broker"),
    (f"ha:{SECRET}@b/x", "ha:***@b/x"),
])
def test_redact(url: str, shown: str) -> None:
    assert redact(url) == shown


def _args(url: str, password_file: Path | None = None) -> argparse.Namespace:
    return argparse.Namespace(mqtt=url, mqtt_ca=None, mqtt_cert=None, mqtt_key=None,
                              mqtt_insecure=False, mqtt_password_file=password_file)


def test_the_password_file_then_the_environment_then_the_url(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    notes: list[str] = []
    file = tmp_path / "pw"
    file.write_text("from-file\nignored second line\n")
    monkeypatch.setenv(PASSWORD_ENV, "from-env")
    assert broker_from_args(_args("mqtt://ha:url@b", file), notes.append).password == "from-file"
    assert broker_from_args(_args("mqtt://ha:url@b"), notes.append).password == "from-env"
    assert notes == []
    monkeypatch.delenv(PASSWORD_ENV)
    assert broker_from_args(_args("mqtt://ha:url@b"), notes.append).password == "url"
    assert len(notes) == 1 and "visible to every local user" in notes[0]
    assert "url" not in repr(broker_from_args(_args("mqtt://ha:url@b")))


@pytest.mark.parametrize("content, needle", [
    (None, "cannot read the password file"),
    ("", "first line is empty"),
    ("\nsecond", "first line is empty"),
    (b"\xff\xfe", "not UTF-8"),
])
def test_an_unusable_password_file_is_one_line(tmp_path: Path, content: str | bytes | None,
                                               needle: str) -> None:
    file = tmp_path / "pw"
    if isinstance(content, bytes):
        file.write_bytes(content)
    elif content is not None:
        file.write_text(content)
    with pytest.raises(MqttError, match=needle) as caught:
        broker_from_args(_args("mqtt://ha@b", file))
    assert str(caught.value).startswith(f"{file}: ")


def test_a_password_without_a_user_is_refused(tmp_path: Path) -> None:
    file = tmp_path / "pw"
    file.write_text(SECRET)
    with pytest.raises(MqttError, match="needs a user name") as caught:
        broker_from_args(_args("mqtt://b", file))
    assert SECRET not in str(caught.value)


@pytest.mark.slow
@needs_login_broker
def test_a_login_broker_every_way_and_no_output_shows_the_password(tmp_path: Path) -> None:
    passwd = tmp_path / "passwd"
    subprocess.run([MOSQUITTO_PASSWD, "-b", "-c", str(passwd), "ha", SECRET], check=True,
                   capture_output=True, timeout=10)
    broker = Broker(tmp_path / "broker", extra=f"password_file {passwd}\n")
    broker.config.write_text(broker.config.read_text().replace("allow_anonymous true",
                                                               "allow_anonymous false"))
    broker.start()
    file = tmp_path / "pw"
    file.write_text(SECRET + "\n")
    at = f"127.0.0.1:{broker.port}"
    os.environ[PASSWORD_ENV] = SECRET
    try:
        tools = {
            "file": Tool("host.infer", "--quiet", "--mqtt", f"mqtt://ha@{at}",
                         "--mqtt-password-file", str(file), "--site", "f", "--web", "0"),
            "env": Tool("host.dashboard", "--mqtt", f"mqtt://ha@{at}", "--web", "0"),
        }
    finally:
        del os.environ[PASSWORD_ENV]
    tools["url"] = Tool("host.infer", "--quiet", "--mqtt", f"mqtt://ha:{SECRET}@{at}",
                        "--site", "u")
    tools["wrong"] = Tool("host.infer", "--quiet", "--mqtt", f"mqtt://ha:WRONG{SECRET}@{at}",
                          "--site", "w")
    try:
        for name in ("file", "url"):
            wait_for(lambda n=name: "MQTT: connected to mqtt://" in tools[n].stderr, 60,
                     f"{name} to log in")
        wait_for(lambda: "MQTT: connected, subscribed" in tools["env"].stderr, 60,
                 "the dashboard to log in")
        wait_for(lambda: "refused the connection" in tools["wrong"].stderr, 60,
                 "the wrong password refused")
    finally:
        for tool in tools.values():
            tool.interrupt()
        broker.stop()
    assert "visible to every local user" in tools["url"].stderr
    assert "visible to every local user" not in tools["file"].stderr
    for name, tool in tools.items():
        everything = tool.stderr + tool.stdout
        assert "# " in everything, name  # it did say things
        assert SECRET not in everything, (name, everything)
    assert "MQTT mqtt://" in tools["file"].stdout + tools["file"].stderr  # the summary
