"""The live web view: an aiohttp server on its own thread, pushing state over a websocket.

GET /            the page (host/runtime/web_static/index.html, plain HTML + JS)
GET /static/...  its script and style
GET /state.json  everything the page knows now (sites, layouts, latest states)
GET /ws          a websocket: first {"type": "snapshot", "sites": ...}, then one
                 message per change: {"type": "state" | "layout" | "availability" |
                 "forget", ...}

A site's availability is "online" while its source runs, "ended" once a replay or
--sim has ended (host.infer keeps serving the page), "offline" when its host.infer
stopped or died (MQTT's last will); "forget" removes a site from the page.

Every request passes `HostGuard` first: its `Host` must name a loopback address or the
host the view was bound to (a DNS-rebinding page sends its own name), and an `Origin`,
when a browser sends one, must be the view itself (another site's page opening the
websocket sends its own); anything else is a 403, counted.

`LiveView` is fed from any thread (host.infer's tick thread, host.dashboard's MQTT
thread) with `update_state`, `update_layout` and `update_availability`; each only
schedules the change on the server's event loop and returns. A slow browser gets
its messages dropped (a bounded queue per client), never the caller delayed.
"""

from __future__ import annotations

import asyncio
import errno
import ipaddress
import json
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np
from aiohttp import WSCloseCode, WSMsgType, web

from host.core.errors import WifiDistanceError
from host.core.limits import (
    DASHBOARD_MAX_PENDING,
    DASHBOARD_MAX_SITES,
    DASHBOARD_MAX_TARGETS,
    NODES_MAX,
)
from host.runtime.output import NO_TRUTH, TruthColumns
from host.runtime.state import (
    HeadingAt,
    PositionAt,
    RateGate,
    target_states,
    truth_snapshot,
)
from host.runtime.tick_result import TickResult

STATIC_DIR = Path(__file__).resolve().parent / "web_static"
DEFAULT_WEB_RATE_HZ = 5.0
_CLIENT_QUEUE = 200
HISTORY_S = 60.0  # the RSSI chart's span
HISTORY_MAX = 3000  # its points per site: 60 s at 50 updates a second, however many come


class WebError(WifiDistanceError, ValueError):
    """A --web address that cannot be used (one line)."""


def parse_listen(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """'8080' -> loopback:8080; 'HOST:PORT' binds HOST (0.0.0.0 for every interface)."""
    host, _, port = text.rpartition(":")
    host = host.strip("[]") or default_host
    try:
        number = int(port)
    except ValueError:
        raise WebError(f"--web {text!r}: expected [HOST:]PORT") from None
    if not 0 <= number <= 65535:
        raise WebError(f"--web {text!r}: port {number} is not in 0-65535")
    return host, number


LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
WILDCARD_HOSTS = frozenset({"", "0.0.0.0", "::"})


def url_host(host: str) -> str:
    """A host as it goes into a URL: an IPv6 address in brackets."""
    return f"[{host}]" if ":" in host else host


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


class HostGuard:
    """Which Host and Origin headers the view answers.

    Names: the loopback ones and the host it was bound to. Bound to every interface,
    also this machine's host name and any address literal (a rebinding page can only
    send a name it owns, never a bare address)."""

    def __init__(self, bind_host: str) -> None:
        bind = bind_host.strip("[]").lower()
        self.wildcard = bind in WILDCARD_HOSTS
        names = set(LOOPBACK_NAMES)
        if self.wildcard:
            names.add(socket.gethostname().lower())
        else:
            names.add(bind)
        self.names = frozenset(names)

    @staticmethod
    def _split(authority: str) -> tuple[str, int | None] | None:
        try:
            parts = urlsplit("//" + authority)
            name, port = parts.hostname, parts.port
        except ValueError:
            return None
        if name is None or parts.path or parts.query or parts.username is not None:
            return None
        return name.rstrip("."), port

    def host_allowed(self, host_header: str | None) -> bool:
        split = self._split(host_header or "")
        if split is None:
            return False
        name = split[0]
        return name in self.names or (self.wildcard and _is_ip(name))

    def origin_allowed(self, origin: str | None, host_header: str | None) -> bool:
        """No Origin (not a browser's cross-site request) or the view's own origin."""
        if origin is None:
            return True
        parts = urlsplit(origin)
        if parts.scheme != "http" or not parts.netloc:
            return False  # the view serves plain HTTP; "null" (sandboxed, file://) too
        mine, theirs = self._split(host_header or ""), self._split(parts.netloc)
        if mine is None or theirs is None:
            return False
        return (theirs[0], theirs[1] or 80) == (mine[0], mine[1] or 80)

    def refusal(self, request: web.Request) -> str | None:
        host = request.headers.get("Host")
        if not self.host_allowed(host):
            return f"Host {host!r} is not this view's"
        if not self.origin_allowed(request.headers.get("Origin"), host):
            return f"Origin {request.headers.get('Origin')!r} is not this view's"
        return None


class LiveView:
    """What the page shows, held on the server's loop, plus the server itself."""

    def __init__(self, host: str, port: int, title: str = "wifi-distance") -> None:
        self.host = host
        self.port = port
        self.title = title
        self.sites: dict[str, dict[str, Any]] = {}
        self._clients: set[asyncio.Queue[str | None]] = set()
        self._sockets: set[web.WebSocketResponse] = set()  # open pages, closed on shutdown
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: web.AppRunner | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: str | None = None  # why the server could not start
        self.dropped = 0
        self.refused = 0  # requests answered 403 by the HostGuard
        self.dropped_updates = 0  # past DASHBOARD_MAX_SITES / _TARGETS / _PENDING
        self._pending = 0  # calls handed to the loop, not yet run
        self._pending_lock = threading.Lock()
        self.guard = HostGuard(host)
        self._history: dict[str, deque[tuple[float, dict[str, Any]]]] = {}

    @property
    def url(self) -> str:
        host = {"": "127.0.0.1", "0.0.0.0": "127.0.0.1", "::": "::1"}.get(self.host, self.host)
        return f"http://{url_host(host)}:{self.port}/"

    # --- lifecycle ----------------------------------------------------------------------

    def start(self, timeout: float = 10.0) -> None:
        """Bind and serve; raises WebError (port taken, bad address) before returning."""
        self._thread = threading.Thread(target=self._serve, name="web-view", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise WebError(f"--web {url_host(self.host)}:{self.port}: server did not start")
        if self._error is not None:
            raise WebError(f"--web {url_host(self.host)}:{self.port}: {self._error}")

    def _serve(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._start_site())
        except OSError as exc:
            self._error = exc.strerror or str(exc)
            if exc.errno == errno.EADDRINUSE:
                self._error = (f"{self._error}: another program has that port; choose "
                               "another, or `--web 0` for any free port (the address is "
                               "printed)")
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        loop.run_forever()
        loop.run_until_complete(self._shutdown())
        loop.close()

    async def _start_site(self) -> None:
        app = web.Application(middlewares=[self._guarded])
        app.router.add_get("/", self._index)
        app.router.add_get("/state.json", self._state_json)
        app.router.add_get("/ws", self._websocket)
        app.router.add_static("/static/", STATIC_DIR)
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        await site.start()
        server = site._server  # the bound socket tells the port chosen for port 0
        if isinstance(server, asyncio.Server) and server.sockets:
            self.port = server.sockets[0].getsockname()[1]

    @web.middleware
    async def _guarded(self, request: web.Request, handler: Callable[..., Any]) -> Any:
        reason = self.guard.refusal(request)
        if reason is not None:
            self.refused += 1
            return web.Response(status=403, text=f"forbidden: {reason}\n")
        return await handler(request)

    async def _shutdown(self) -> None:
        for q in list(self._clients):
            q.put_nowait(None)
        # An open page's websocket handler would otherwise keep the runner's cleanup
        # waiting (aiohttp's shutdown timeout) past close()'s join: Ctrl-C took 5 s.
        for ws in list(self._sockets):
            await ws.close(code=WSCloseCode.GOING_AWAY, message=b"server stopping")
        if self._runner is not None:
            await self._runner.cleanup()

    def close(self) -> None:
        if self._loop is not None and self._thread is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=5.0)

    # --- feeding (any thread) -----------------------------------------------------------

    def _call(self, fn: Callable[..., None], *args: Any) -> None:
        """Run fn on the server's loop; dropped (counted) while the loop is this far behind,
        so a flood costs a bounded queue, not memory without end."""
        if self._loop is None or not self._ready.is_set() or self._error is not None:
            return
        with self._pending_lock:
            if self._pending >= DASHBOARD_MAX_PENDING:
                self.dropped_updates += 1
                return
            self._pending += 1
        self._loop.call_soon_threadsafe(self._run_pending, fn, args)

    def _run_pending(self, fn: Callable[..., None], args: tuple[Any, ...]) -> None:
        with self._pending_lock:
            self._pending -= 1
        fn(*args)

    def update_layout(self, site: str, layout: dict[str, Any]) -> None:
        self._call(self._apply, "layout", site, layout)

    def update_availability(self, site: str, value: str) -> None:
        self._call(self._apply, "availability", site, value)

    def forget_site(self, site: str) -> None:
        """Take a site off the page (host.dashboard --forget cleared its retained topics)."""
        self._call(self._forget, site)

    def update_state(self, site: str, state: dict[str, Any]) -> None:
        self._call(self._apply, "state", site, state)

    def update_states(self, site: str, make: Callable[[], list[dict[str, Any]]]) -> None:
        """States built on the server's thread (keeps JSON work off the caller's)."""
        self._call(self._apply_many, site, make)

    # --- the server's loop --------------------------------------------------------------

    def _site(self, site: str) -> dict[str, Any] | None:
        if site not in self.sites:
            if len(self.sites) >= DASHBOARD_MAX_SITES:
                return None
            self.sites[site] = {"layout": None, "availability": None, "targets": {}}
            self._history[site] = deque(maxlen=HISTORY_MAX)
        return self.sites[site]

    def _forget(self, site: str) -> None:
        if self.sites.pop(site, None) is None:
            return
        self._history.pop(site, None)
        self._broadcast(json.dumps({"type": "forget", "site": site}))

    def _apply_many(self, site: str, make: Callable[[], list[dict[str, Any]]]) -> None:
        for state in make():
            self._apply("state", site, state)

    def _apply(self, kind: str, site: str, value: Any) -> None:
        """One change, held and sent to every page; past the limits on sites and targets
        per site (memory under a flood of names) dropped and counted."""
        entry = self._site(site)
        key = str(value["target"]) if kind == "state" else ""
        if entry is None or (kind == "state" and key not in entry["targets"]
                             and len(entry["targets"]) >= DASHBOARD_MAX_TARGETS):
            self.dropped_updates += 1
            return
        message: dict[str, Any] = {"type": kind, "site": site}
        if kind == "state":
            entry["targets"][key] = value
            self._remember(site, entry)
            message["target"] = value["target"]
            message["state"] = value
        elif kind == "layout":
            entry["layout"] = value
            message["layout"] = value
        else:
            entry["availability"] = value
            message["value"] = value
        self._broadcast(json.dumps(message))

    def _broadcast(self, text: str) -> None:
        for q in self._clients:
            try:
                q.put_nowait(text)
            except asyncio.QueueFull:
                self.dropped += 1

    def _remember(self, site: str, entry: dict[str, Any]) -> None:
        """Every node's latest RSSI over the last minute, for a page opened later."""
        now = time.monotonic()
        rssi: dict[str, Any] = {}
        for state in entry["targets"].values():
            values = state.get("rssi_dbm")
            if isinstance(values, dict):  # numbers only, NODES_MAX of them: bounded history
                rssi.update((k, v) for k, v in values.items()
                            if v is None or type(v) in (int, float))
        if len(rssi) > NODES_MAX:
            rssi = dict(list(rssi.items())[:NODES_MAX])
        history = self._history[site]
        history.append((now, rssi))
        while history and history[0][0] < now - HISTORY_S:
            history.popleft()

    def _snapshot(self) -> dict[str, Any]:
        now = time.monotonic()
        sites = {name: {**entry, "history": [{"age_ms": round((now - t) * 1e3), "rssi": r}
                                             for t, r in self._history[name]]}
                 for name, entry in self.sites.items()}
        return {"type": "snapshot", "title": self.title, "sites": sites}

    async def _index(self, request: web.Request) -> web.FileResponse:
        return web.FileResponse(STATIC_DIR / "index.html")

    async def _state_json(self, request: web.Request) -> web.Response:
        return web.json_response(self._snapshot())

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=20.0)
        await ws.prepare(request)
        q: asyncio.Queue[str | None] = asyncio.Queue(maxsize=_CLIENT_QUEUE)
        self._clients.add(q)
        self._sockets.add(ws)
        sender = asyncio.ensure_future(self._send(ws, q))
        try:
            await ws.send_str(json.dumps(self._snapshot()))
            async for msg in ws:  # the page sends nothing; this notices it going away
                if msg.type in (WSMsgType.ERROR, WSMsgType.CLOSE):
                    break
        finally:
            self._clients.discard(q)
            self._sockets.discard(ws)
            sender.cancel()
        return ws

    @staticmethod
    async def _send(ws: web.WebSocketResponse, q: asyncio.Queue[str | None]) -> None:
        while (text := await q.get()) is not None:
            if ws.closed:
                return
            try:
                await ws.send_str(text)
            except (ConnectionError, RuntimeError):
                return


class WebSink:
    """An output of host.infer: each target's state to the live view, a few times a second."""

    def __init__(self, view: LiveView, site: str, edges: list[float],
                 layout: dict[str, Any],
                 truth_position: PositionAt | None = None,
                 truth_heading: HeadingAt | None = None,
                 rate_hz: float = DEFAULT_WEB_RATE_HZ) -> None:
        self.view = view
        self.site = site
        self.edges = np.asarray(edges, dtype=np.float64)
        self.truth_position = truth_position
        self.truth_heading = truth_heading
        self._gate = RateGate(rate_hz)
        view.update_layout(site, layout)
        view.update_availability(site, "online")

    def write(self, result: TickResult, truth: TruthColumns = NO_TRUTH) -> None:
        if not self._gate.due():
            return
        snapshot = truth_snapshot(truth, result.t_s, self.truth_position, self.truth_heading)
        self.view.update_states(self.site, lambda: target_states(result, self.edges,
                                                                 self.site, snapshot))

    def close(self) -> None:
        """The source is done: the page says so (its server may keep serving)."""
        self.view.update_availability(self.site, "ended")
