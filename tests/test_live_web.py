"""The live web view in a real headless Chromium: host.infer --web, and host.dashboard
showing two host.infer processes (two sites) through one real Mosquitto."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

import pytest
from support.export_model import stream_chunks, tiny_model
from support.live import (
    CHROMIUM,
    MOSQUITTO,
    PAGE_TARGETS_JS,
    ROOT,
    Broker,
    Browser,
    Tool,
    wait_for,
)
from support.ptys import feed, new_pty

from host.core.session import CameraSample, read_camera, write_camera

pytestmark = pytest.mark.slow  # a real headless Chromium

needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed")
needs_mosquitto = pytest.mark.skipif(MOSQUITTO is None, reason="mosquitto not installed")
DISTANCE = re.compile(r"^\d+\.\d\d m$")


@pytest.fixture
def browser():
    b = Browser()
    yield b
    b.close()


def _shown(b: Browser) -> dict:
    return b.eval(PAGE_TARGETS_JS) or {}


@needs_chromium
def test_infer_web_view_shows_the_distance_and_updates(browser: Browser) -> None:
    infer = Tool("host.infer", "--quiet", "--web", "0", "--site", "lab", "--speed", "2")
    try:
        url = infer.web_url()
        assert url.startswith("http://127.0.0.1:")  # loopback unless told otherwise
        browser.open(url)
        first = wait_for(lambda: (r := _shown(browser).get("lab", {}).get("0"))
                         and DISTANCE.match(r[0]) and r, 60, "a distance on the page")
        later = wait_for(lambda: (r := _shown(browser)["lab"]["0"]) and r[1] > first[1] + 1
                         and r, 30, "the page to update")
        assert DISTANCE.match(later[0])
        # What the page shows is what the server holds (the page is not making it up).
        with urllib.request.urlopen(url + "state.json", timeout=10) as r:
            state = json.load(r)["sites"]["lab"]["targets"]["0"]
        assert abs(state["t_s"] - later[1]) < 5 and state["distance_m"] > 0
        mae = browser.eval("document.querySelector('.mae-big').textContent")
        assert "running MAE" in mae and "constant baseline" in mae
        assert browser.eval("document.querySelectorAll('canvas.arena, canvas.rssi').length") == 2
    finally:
        infer.interrupt()
    assert "web view http://127.0.0.1:" in infer.stderr


@needs_chromium
@needs_mosquitto
def test_dashboard_lists_both_sites_with_live_distances(tmp_path: Path, browser: Browser
                                                        ) -> None:
    broker = Broker(tmp_path)
    broker.start()
    rooms = [Tool("host.infer", "--quiet", "--mqtt", broker.url, "--site", site,
                  "--mqtt-rate", "2") for site in ("north", "south")]
    dashboard = Tool("host.dashboard", "--mqtt", broker.url, "--web", "0")
    try:
        browser.open(dashboard.web_url())

        def both() -> dict | None:
            shown = _shown(browser)
            ok = all(DISTANCE.match(shown.get(site, {}).get("0", ["", 0])[0])
                     for site in ("north", "south"))
            return shown if ok else None
        first = wait_for(both, 90, "both sites' targets with distances")
        wait_for(lambda: all(_shown(browser)[s]["0"][1] > first[s]["0"][1]
                             for s in ("north", "south")), 30, "both sites to update")
        online = browser.eval("[...document.querySelectorAll('.avail')].map(e => "
                              "e.textContent)")
        assert online == ["online", "online"]
        rooms[0].kill()  # north's last will: the page says so
        wait_for(lambda: browser.eval(
            "document.querySelector('#site-north .avail').textContent") == "offline", 15,
            "north offline on the page")
    finally:
        for tool in rooms:
            tool.kill()
        dashboard.interrupt()
        broker.stop()
    assert "messages from 2 sites" in dashboard.stderr


def _demo_with_marker_heading(directory: Path) -> Path:
    """The bundled demo recording, its camera.csv rewritten as a marker camera would have
    written it: each row's heading the direction the robot drove in (marker 7)."""
    demo = ROOT / "host/data/demo"
    directory.mkdir()
    for name in ("raw.bin", "session.json"):
        shutil.copyfile(demo / name, directory / name)
    track = read_camera(demo / "camera.csv")
    rows = []
    for k, s in enumerate(track):
        ahead = track[min(k + 5, len(track) - 1)]
        heading = math.degrees(math.atan2(ahead.y_m - s.y_m, ahead.x_m - s.x_m))
        seen = s.quality > 0 and ahead.quality > 0 and math.isfinite(heading)
        rows.append(CameraSample(s.t_s, s.x_m, s.y_m, s.quality,
                                 heading if seen else math.nan, 7 if seen else None,
                                 "marker" if seen else "none"))
    write_camera(directory / "camera.csv", rows)
    return directory


@needs_chromium
def test_web_view_draws_the_cameras_heading_arrow(tmp_path: Path, browser: Browser) -> None:
    """A replay whose camera.csv has the marker's heading: the state carries it and the
    page draws the arrow on the camera's cross with that heading."""
    session = _demo_with_marker_heading(tmp_path / "demo")
    infer = Tool("host.infer", "--quiet", "--web", "0", "--site", "lab", "--replay",
                 str(session), "--speed", "2")
    try:
        url = infer.web_url()
        browser.open(url)
        wait_for(lambda: browser.eval("typeof drawHeading === 'function'"), 30, "the page")
        browser.eval("window.arrows = []; const drawn = drawHeading; "
                     "window.drawHeading = (ctx, px, py, t, c) => "
                     "{ window.arrows.push([t.heading_deg, t.heading_source]); "
                     "drawn(ctx, px, py, t, c); }")
        arrows = wait_for(lambda: browser.eval("window.arrows.length > 3 && window.arrows"),
                          60, "the heading arrow drawn")
        assert all(0 <= deg < 360 and source == "marker" for deg, source in arrows)
        with urllib.request.urlopen(url + "state.json", timeout=10) as r:
            truth = json.load(r)["sites"]["lab"]["targets"]["0"]["truth"]
        assert truth["heading_source"] == "marker" and 0 <= truth["heading_deg"] < 360
    finally:
        infer.interrupt()


def test_web_port_in_use_is_one_line_and_exit_2() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "host.infer", "--fast", "--quiet",
                               "--web", str(port)], capture_output=True, text=True,
                              timeout=120)
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith(f"host.infer: error: --web 127.0.0.1:{port}: "), last
    assert "Traceback" not in proc.stderr


@needs_chromium
def test_web_view_of_a_live_port_through_a_real_pty(tmp_path: Path, browser: Browser,
                                                    tmp_path_factory: pytest.TempPathFactory
                                                    ) -> None:
    """A port has no session file: no node positions, but the distance is on the page."""
    model = tiny_model(tmp_path_factory)
    link = tmp_path / "coordinator"
    master = new_pty(link)
    stop = threading.Event()
    feeder = threading.Thread(target=feed, args=(master, stream_chunks(40.0), stop))
    feeder.start()
    infer = Tool("host.infer", "--onnx", str(model), "--port", str(link), "--quiet",
                 "--web", "0", "--site", "bench")
    try:
        url = infer.web_url()
        browser.open(url)
        wait_for(lambda: DISTANCE.match(_shown(browser).get("bench", {}).get("0", [""])[0]),
                 60, "a distance from the port on the page")
        with urllib.request.urlopen(url + "state.json", timeout=10) as r:
            site = json.load(r)["sites"]["bench"]
        assert site["layout"]["wap"] is None and site["layout"]["nodes"] == []
        assert site["targets"]["0"]["truth"] is None  # no camera on a live port
        assert "No ground truth" in browser.eval("document.querySelector('.mae-big')"
                                                 ".textContent")
    finally:
        infer.interrupt()
        stop.set()
        feeder.join()
        os.close(master)
