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
from support.export_model import stream_chunks, tiny_model, write_recording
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

from host.core.camera_file import CameraSample, read_camera, write_camera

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
    infer = Tool("host.infer", "--quiet", "--web", "0", "--site", "lab", "--speed", "2",
                 "--interval", "0.9")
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
        assert state["interval_level"] == 0.9  # --interval's level, not a constant
        interval = browser.eval("document.querySelector('tr[data-target] td.interval')"
                                ".textContent")
        assert interval.endswith("m (90%)"), interval
        mae = browser.eval("document.querySelector('.mae-big').textContent")
        assert "running MAE" in mae and "constant baseline" in mae
        assert browser.eval("document.querySelectorAll('canvas.arena, canvas.rssi').length") == 2
        # Ctrl-C with the page open: the server closes its websocket and the tool exits
        # (it used to wait out a 5 s join on the page's open handler), the page says so.
        assert infer.interrupt(timeout=4) == 0
        wait_for(lambda: browser.eval("document.getElementById('connection').textContent")
                 == "ended; server stopped", 10, "the page to say the server stopped")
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
        # its target is offline too, not the `ok` of its last state; south's is live
        north = browser.eval("document.querySelector('#site-north td.status').textContent")
        assert north.startswith("offline (last: "), north
        assert browser.eval("document.querySelector('#site-south td.status')"
                            ".textContent").startswith("ok")
        # forgotten on request: the broker's retained topics cleared, the page updated
        forget = subprocess.run([sys.executable, "-m", "host.dashboard", "--mqtt",
                                 broker.url, "--forget", "north"], capture_output=True,
                                text=True, timeout=60)
        assert forget.returncode == 0, forget.stderr
        cleared = re.search(r"forgot site north: cleared (\d+) retained topics",
                            forget.stderr)
        assert cleared and int(cleared.group(1)) == 4, forget.stderr  # avail, layout, 2 HA
        wait_for(lambda: browser.eval("document.querySelector('#site-north') === null"), 15,
                 "north gone from the page")
        assert browser.eval("document.querySelector('#site-south') !== null")
        left = subprocess.run(["mosquitto_sub", "-p", str(broker.port), "-t",
                               "wifi-distance/north/#", "-t", "homeassistant/#", "-v",
                               "--retained-only", "-W", "2"], capture_output=True, text=True)
        assert "north" not in left.stdout, left.stdout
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


@needs_chromium
def test_web_view_says_the_heading_is_used_with_its_pattern_and_path_loss_law(
        tmp_path: Path, browser: Browser) -> None:
    """The same replay with the camera's heading used: the page says the heading is
    used, the pattern's peak-to-peak, and once warm that the path-loss law is used; the
    state carries the law's fields."""
    session = _demo_with_marker_heading(tmp_path / "demo")
    infer = Tool("host.infer", "--quiet", "--web", "0", "--site", "lab", "--replay",
                 str(session), "--speed", "10", "--heading-from", "camera")
    try:
        url = infer.web_url()
        browser.open(url)
        text = wait_for(lambda: (t := browser.eval("document.body.innerText")) and
                        "path-loss law used" in t and t, 90, "the law used on the page")
        assert re.search(r"heading camera: used; pattern [\d.]+ ± [\d.]+ dB p-p \(learned, "
                         r"(settled|settling)\); path-loss law used \(σ [\d.]+ dB\)", text)
        with urllib.request.urlopen(url + "state.json", timeout=10) as r:
            heading = json.load(r)["sites"]["lab"]["targets"]["0"]["heading"]
        law = heading["pattern"]["path_loss"]
        assert heading["used"] and law["warm"] and law["sigma_db"] >= 1.0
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
    assert "`--web 0` for any free port" in last  # the next step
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


ARENA_OUTLINE_PIXELS_JS = """(() => {
  const cv = document.querySelector('canvas.arena');
  const d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
  let n = 0;  // the arena outline's colour, #8a93a6
  for (let i = 0; i < d.length; i += 4)
    if (d[i] === 138 && d[i + 1] === 147 && d[i + 2] === 166) n++;
  return n;
})()"""


@needs_chromium
def test_page_opened_after_a_replay_ended_is_served_and_says_ended(
        tmp_path: Path, browser: Browser, tmp_path_factory: pytest.TempPathFactory) -> None:
    """The replay ends; the page still answers (until Ctrl-C), says "ended", shows no
    `ok`, and explains its terms to a reader who has not seen the code."""
    model = tiny_model(tmp_path_factory)
    recording = write_recording(tmp_path / "session", seconds=8.0)
    infer = Tool("host.infer", "--onnx", str(model), "--replay", str(recording), "--speed",
                 "max", "--quiet", "--web", "0", "--site", "lab")
    try:
        url = infer.web_url()
        wait_for(lambda: "the source has ended; the web view stays at" in infer.stderr, 60,
                 "the end of the replay")
        assert "until Ctrl-C" in infer.stderr and infer.proc.poll() is None
        browser.open(url)  # opened after the end: served, not "connection refused"
        wait_for(lambda: _shown(browser).get("lab", {}).get("0"), 30, "the last estimate")
        wait_for(lambda: browser.eval("document.querySelector('#site-lab .avail')"
                                      ".textContent") == "ended", 15, "'ended' on the page")
        status = browser.eval("[...document.querySelectorAll('td.status')].map(e => "
                              "e.textContent)")
        assert status and all(s.startswith("ended (last: ") for s in status), status
        assert not any(s.startswith("ok") for s in status)
        assert browser.eval("document.querySelector('tr[data-target]').classList"
                            ".contains('not-live')")
        # every column explained, in a tooltip and in the legend under the table
        titles = browser.eval("[...document.querySelectorAll('th')].map(e => e.title)")
        assert len(titles) == 9 and all(len(t) > 20 for t in titles), titles
        legend = browser.eval("document.querySelector('dl.legend').textContent")
        for term in ("p(bin)", "constant MAE", "always says the training data's mean",
                     "node ages", "'never' = not heard yet", "stated interval"):
            assert term in legend, term
        assert browser.eval(ARENA_OUTLINE_PIXELS_JS) > 40  # the arena's outline is drawn
        with urllib.request.urlopen(url + "state.json", timeout=10) as r:
            assert json.load(r)["sites"]["lab"]["availability"] == "ended"
    finally:
        rc = infer.interrupt()
    assert rc == 0 and "Traceback" not in infer.stderr


def test_web_linger_stops_the_page_after_its_seconds(tmp_path: Path,
                                                     tmp_path_factory: pytest.TempPathFactory
                                                     ) -> None:
    model = tiny_model(tmp_path_factory)
    recording = write_recording(tmp_path / "session", seconds=4.0)
    done = subprocess.run([sys.executable, "-m", "host.infer", "--onnx", str(model),
                           "--replay", str(recording), "--speed", "max", "--quiet", "--web",
                           "0", "--web-linger", "1.5"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "the web view stays at http://127.0.0.1:" in done.stderr
    assert "for 1.5 s (--web-linger)" in done.stderr
