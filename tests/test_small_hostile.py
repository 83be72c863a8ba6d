"""The small ones of issue 25: --site anchored with \\Z, --mqtt-rate and the other
floats that size work bounded, IPv6 web URLs in brackets, the MQTT summary on one line,
and host.collect --layout with a NaN position or duplicate node ids refused before
anything is written."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from support.live import Tool, wait_for

from host.collect.__main__ import main as collect_main
from host.infer.__main__ import main as infer_main
from host.runtime.mqtt import MqttError, check_site, discovery_messages
from host.runtime.web import LiveView, parse_listen

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("site, ok", [
    ("lab", True), ("room-2.north", True), ("x" * 64, True),
    ("lab\n", False), ("lab\r", False), ("\nlab", False), ("la b", False), ("", False),
    ("x" * 65, False), ("a/b", False), ("#", False), ("+", False), ("lab\x00", False),
])
def test_site_names(site: str, ok: bool) -> None:
    if ok:
        assert check_site(site) == site
    else:
        with pytest.raises(MqttError, match="--site"):
            check_site(site)


@pytest.mark.parametrize("args, needle", [
    (["--mqtt-rate", "1e-300"], "--mqtt-rate: '1e-300' is outside [0.01, 50] Hz"),
    (["--mqtt-rate", "inf"], "--mqtt-rate: 'inf' is outside"),
    (["--mqtt-rate", "nan"], "--mqtt-rate: 'nan' is outside"),
    (["--mqtt-rate", "1e6"], "--mqtt-rate: '1e6' is outside"),
    (["--stale-after", "1e300"], "--stale-after: '1e300' is outside (0, 3600] s"),
    (["--max-age", "0"], "--max-age: '0' is outside"),
    (["--node-wait", "-1"], "--node-wait: '-1' is outside"),
    (["--interval", "7"], "--interval: '7' is outside (0, 1]"),
    (["--interval", "0"], "--interval: '0' is outside"),
    (["--sim-minutes", "1e12"], "--sim-minutes: '1e12' is outside"),
])
def test_floats_that_size_work_are_bounded(args: list[str], needle: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        infer_main(["--fast", "--quiet", *args])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("host.infer: error: argument ") and needle in err[-1], err


def test_expire_after_stays_a_small_number() -> None:
    for rate in (0.01, 2.0, 50.0):
        config = json.loads(discovery_messages("lab", 0, "m", rate_hz=rate)[0][1])
        assert 30 <= config["expire_after"] <= 300


@pytest.mark.parametrize("args, needle", [
    (["--duration", "1e300"], "--duration: '1e300' is outside"),
    (["--duration", "nan"], "--duration: 'nan' is outside"),
    (["--status-every", "0"], "--status-every: '0' is outside"),
])
def test_collect_floats_are_bounded(tmp_path: Path, args: list[str], needle: str,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        collect_main(["record", "--out", str(tmp_path / "s"), *args])
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def _ipv6() -> bool:
    try:
        with socket.socket(socket.AF_INET6) as s:
            s.bind(("::1", 0))
        return True
    except OSError:
        return False


@pytest.mark.parametrize("listen, url_host", [
    ("[::1]:0", "[::1]"), ("[::]:0", "[::1]"), ("0.0.0.0:0", "127.0.0.1"),
    ("0", "127.0.0.1"),
])
def test_web_urls_put_ipv6_in_brackets(listen: str, url_host: str) -> None:
    if ":" in url_host and not _ipv6():
        pytest.skip("no IPv6 loopback here")
    view = LiveView(*parse_listen(listen))
    view.start()
    try:
        assert view.url == f"http://{url_host}:{view.port}/"
    finally:
        view.close()


@pytest.mark.slow  # a host.infer process
def test_infer_prints_an_ipv6_web_url_that_works() -> None:
    if not _ipv6():
        pytest.skip("no IPv6 loopback here")
    tool = Tool("host.infer", "--quiet", "--web", "[::]:0", "--speed", "4")
    try:
        url = tool.web_url()
        assert url.startswith("http://[::1]:"), url
        import urllib.request
        with urllib.request.urlopen(url + "state.json", timeout=10) as r:
            assert json.load(r)["type"] == "snapshot"
        wait_for(lambda: "# coordinator " in tool.stderr, 60, "the tick loop to run")
    finally:
        tool.interrupt()
    summary = [line for line in tool.stdout.splitlines() + tool.stderr.splitlines()
               if line.startswith("# web view http://")]
    assert len(summary) == 1 and "[::1]" in summary[0], tool.stderr


LAYOUTS = {
    "NaN WAP": ('{"wap": {"x_m": NaN, "y_m": 0}, "nodes": [{"node_id": 0, "role": '
                '"target"}]}', "wap"),
    "infinite node": ('{"wap": {"x_m": 0, "y_m": 0}, "nodes": [{"node_id": 1, "role": '
                      '"reference", "x_m": Infinity, "y_m": 0}]}', "x_m inf is not"),
    "duplicate node ids": ('{"wap": {"x_m": 0, "y_m": 0}, "nodes": [{"node_id": 1, "role": '
                           '"reference"}, {"node_id": 1, "role": "reference"}]}',
                           "node id 1 is listed twice"),
    "unknown role": ('{"wap": {"x_m": 0, "y_m": 0}, "nodes": [{"node_id": 1, "role": '
                     '"anchor"}]}', "unknown role"),
    "no nodes": ('{"wap": {"x_m": 0, "y_m": 0}}', "nodes is not a non-empty list"),
    "a list": ("[1, 2]", "holds a JSON list"),
    "deep": ("[" * 100_000, "JSON nested too deeply"),
}


@pytest.mark.slow  # a host.collect process each
@pytest.mark.parametrize("case", list(LAYOUTS))
def test_collect_layout_is_checked_before_anything_is_written(tmp_path: Path,
                                                              case: str) -> None:
    text, needle = LAYOUTS[case]
    layout = tmp_path / "layout.json"
    layout.write_text(text)
    out = tmp_path / "s"
    proc = subprocess.run([sys.executable, "-m", "host.collect", "record", "--port",
                           str(ROOT / "host" / "data" / "demo" / "raw.bin"), "--layout",
                           str(layout), "--out", str(out), "--speed", "max", "--quiet"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("host.collect: error: ") and str(layout) in last, last
    assert needle in last and "Traceback" not in proc.stderr
    assert not (out / "session.json").exists() and not (out / "raw.bin").exists()
