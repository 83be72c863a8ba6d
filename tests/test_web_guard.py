"""The web view answers only its own pages: Host and Origin checked on every request.

Table-driven on the guard itself, then the real server (aiohttp) over real sockets with
a rebinding Host header, then a real headless Chromium: a page on another origin (the
same machine, another port) and a rebinding name (Chromium's resolver maps it to
127.0.0.1) open the websocket and fetch /state.json, and get nothing; the view's own
page, running the same script, gets the snapshot."""

from __future__ import annotations

import http.client
import http.server
import json
import threading
from collections.abc import Iterator

import pytest
from support.live import CHROMIUM, Browser, wait_for

from host.runtime.web import HostGuard, LiveView

needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed")
SECRET_STATE = {"target": 0, "t_s": 1.0, "distance_m": 4.321, "status": "ok"}


@pytest.mark.parametrize("bind, host, allowed", [
    ("127.0.0.1", "127.0.0.1:8080", True),
    ("127.0.0.1", "localhost:8080", True),
    ("127.0.0.1", "LOCALHOST.:8080", True),
    ("127.0.0.1", "[::1]:8080", True),
    ("127.0.0.1", "evil.test:8080", False),          # DNS rebinding
    ("127.0.0.1", "127.0.0.1.evil.test:8080", False),
    ("127.0.0.1", "192.168.1.5:8080", False),        # bound to loopback only
    ("127.0.0.1", "", False),
    ("127.0.0.1", None, False),
    ("127.0.0.1", "127.0.0.1:99999", False),
    ("127.0.0.1", "user@127.0.0.1:8080", False),
    ("127.0.0.1", "127.0.0.1:8080/x", False),
    ("lab-pc.local", "lab-pc.local:8080", True),     # the configured host
    ("lab-pc.local", "other.local:8080", False),
    ("0.0.0.0", "192.168.1.5:8080", True),           # every interface: any address literal
    ("0.0.0.0", "[fe80::1]:8080", True),
    ("0.0.0.0", "evil.test:8080", False),            # ... but no foreign name
    ("::", "localhost:8080", True),
])
def test_host_header(bind: str, host: str | None, allowed: bool) -> None:
    assert HostGuard(bind).host_allowed(host) is allowed


@pytest.mark.parametrize("origin, host, allowed", [
    (None, "127.0.0.1:8080", True),                   # not a browser's cross-site request
    ("http://127.0.0.1:8080", "127.0.0.1:8080", True),
    ("http://localhost:8080", "localhost:8080", True),
    ("http://127.0.0.1:8081", "127.0.0.1:8080", False),  # another port is another origin
    ("http://localhost:8080", "127.0.0.1:8080", False),
    ("http://evil.test", "127.0.0.1:8080", False),
    ("https://127.0.0.1:8080", "127.0.0.1:8080", False),
    ("http://127.0.0.1", "127.0.0.1:80", True),
    ("null", "127.0.0.1:8080", False),                # sandboxed frames, file:// pages
    ("file://", "127.0.0.1:8080", False),
    ("chrome-extension://abc", "127.0.0.1:8080", False),
])
def test_origin_header(origin: str | None, host: str, allowed: bool) -> None:
    assert HostGuard("127.0.0.1").origin_allowed(origin, host) is allowed


@pytest.fixture
def view() -> Iterator[LiveView]:
    v = LiveView("127.0.0.1", 0)
    v.start()
    done = threading.Event()
    v.update_state("lab", SECRET_STATE)
    v._call(done.set)  # runs after the state on the server's loop
    assert done.wait(10)
    yield v
    v.close()


def _get(port: int, path: str, headers: dict[str, str]) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.request("GET", path, headers=headers)
        response = conn.getresponse()
        return response.status, response.read()
    finally:
        conn.close()


@pytest.mark.parametrize("path", ["/", "/state.json", "/ws", "/static/app.js"])
@pytest.mark.parametrize("headers, status", [
    ({}, 200),
    ({"Host": "evil.test:{port}"}, 403),
    ({"Origin": "http://evil.test"}, 403),
    ({"Origin": "http://127.0.0.1:1"}, 403),
    ({"Origin": "null"}, 403),
])
def test_server_refuses_other_hosts_and_origins(view: LiveView, path: str,
                                               headers: dict[str, str], status: int) -> None:
    sent = {k: v.format(port=view.port) for k, v in headers.items()}
    got, body = _get(view.port, path, sent)
    if path == "/ws" and status == 200:
        status = 400  # a plain GET of the websocket, not an upgrade: past the guard
    assert got == status
    if status == 403:
        assert b"4.321" not in body and body.startswith(b"forbidden: ")


class _AttackerPage(http.server.BaseHTTPRequestHandler):
    def do_GET(self) -> None:  # noqa: N802 (the stdlib's name)
        body = b"<!doctype html><title>another site</title><p>hello"
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture
def attacker() -> Iterator[int]:
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _AttackerPage)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


# Opens the websocket and fetches /state.json; everything it gets lands in window.probe.
PROBE_JS = """(() => {
  const p = window.probe = {messages: [], closed: false, fetched: null};
  const ws = new WebSocket(%s);
  ws.onmessage = (e) => p.messages.push(e.data);
  ws.onclose = () => { p.closed = true; };
  fetch(%s).then((r) => r.text()).then((t) => { p.fetched = t; })
    .catch((e) => { p.fetched = 'failed: ' + e; });
  return true;
})()"""


def _probe(browser: Browser, page: str, ws: str, state: str) -> dict:
    browser.open(page)
    wait_for(lambda: browser.eval("document.readyState") == "complete", 30, f"{page} loaded")
    assert browser.eval(PROBE_JS % (json.dumps(ws), json.dumps(state)))
    return wait_for(lambda: (p := browser.eval("window.probe")) and p["fetched"] is not None
                    and (p["closed"] or p["messages"]) and p, 30, "the probe to finish")


@pytest.mark.slow
@needs_chromium
def test_chromium_from_another_origin_or_a_rebinding_name_gets_nothing(
        view: LiveView, attacker: int) -> None:
    browser = Browser(1050, 1000, "--host-resolver-rules=MAP rebind.test 127.0.0.1")
    try:
        own = f"127.0.0.1:{view.port}"
        # The control: the view's own page, the same script, reads the live state.
        mine = _probe(browser, f"http://{own}/", f"ws://{own}/ws", f"http://{own}/state.json")
        assert "4.321" in mine["messages"][0] and "4.321" in mine["fetched"]
        assert view.refused == 0
        cases = [
            # another site's page in the same browser, aimed at the loopback view
            (f"http://127.0.0.1:{attacker}/", f"ws://{own}/ws", f"http://{own}/state.json"),
            # DNS rebinding: the attacker's name now resolves to 127.0.0.1
            (f"http://rebind.test:{attacker}/", f"ws://rebind.test:{view.port}/ws",
             f"http://rebind.test:{view.port}/state.json"),
            (f"http://rebind.test:{view.port}/", f"ws://rebind.test:{view.port}/ws",
             f"http://rebind.test:{view.port}/state.json"),
        ]
        for page, ws, state in cases:
            got = _probe(browser, page, ws, state)
            assert got["closed"] and got["messages"] == [], (page, got)
            assert "4.321" not in got["fetched"], (page, got)
        assert view.refused >= len(cases) + 2  # every websocket, the rebinding fetches
        page = browser.eval("document.body.textContent")  # the last case's page itself
        assert page.startswith("forbidden: Host 'rebind.test:")
    finally:
        browser.close()


HOSTILE_KEYS = ["__proto__", "constructor", "toString", "hasOwnProperty"]


@pytest.mark.slow
@needs_chromium
def test_keys_from_mqtt_never_reach_a_prototype_on_the_page() -> None:
    """Sites, targets and node ids named like Object.prototype's members: each is shown as
    a site or row of its own, and no object on the page gains a property."""
    view = LiveView("127.0.0.1", 0)
    view.start()
    browser = Browser()
    try:
        for key in HOSTILE_KEYS:
            view.update_layout(key, {"wap": {"x_m": 0, "y_m": 0}, "polluted": key,
                                     "nodes": [{"id": key, "x_m": 1, "y_m": 1}]})
            view.update_availability(key, "online")
            view.update_state(key, {**SECRET_STATE, "target": key, "polluted": key,
                                    "rssi_dbm": {key: -50.0, "1": -60.0},
                                    "node_ages_s": {key: 0.1}})
        done = threading.Event()
        view._call(done.set)
        assert done.wait(10)
        browser.open(view.url)
        shown = wait_for(lambda: (n := browser.eval(
            "[...document.querySelectorAll('section.site')].map(s => s.dataset.site)"))
            and len(n) == len(HOSTILE_KEYS) and n, 30, "every hostile site on the page")
        assert sorted(shown) == sorted(HOSTILE_KEYS)
        rows = browser.eval("[...document.querySelectorAll('tr[data-target]')].map("
                            "r => r.dataset.site + '/' + r.dataset.target)")
        assert sorted(rows) == sorted(f"{k}/{k}" for k in HOSTILE_KEYS)
        clean = browser.eval("({}).polluted === undefined && ({}).layout === undefined && "
                             "({}).targets === undefined && typeof ({}).toString === 'function'"
                             " && Object.getPrototypeOf({}) === Object.prototype")
        assert clean is True
    finally:
        browser.close()
        view.close()
