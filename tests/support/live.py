"""Real parts for the live-output tests: a Mosquitto broker, a mosquitto_sub subscriber,
host.infer / host.dashboard processes, and headless Chromium driven over the DevTools
protocol (aiohttp's websocket client).

`python tests/support/live.py URL OUT.png` saves a screenshot of a page (how
docs/img/web-view.png was made)."""

from __future__ import annotations

import asyncio
import base64
import getpass
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import aiohttp

MOSQUITTO = shutil.which("mosquitto") or ("/usr/sbin/mosquitto"
                                          if os.path.exists("/usr/sbin/mosquitto") else None)
MOSQUITTO_SUB = shutil.which("mosquitto_sub")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ROOT = Path(__file__).resolve().parents[2]  # the repository


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(check: Callable[[], Any], timeout: float, what: str, every: float = 0.1) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Broker:
    """/usr/sbin/mosquitto on a free loopback port with its own config; stop/start at will."""

    def __init__(self, directory: Path, extra: str = "") -> None:
        assert MOSQUITTO is not None
        self.port = free_port()
        directory.mkdir(parents=True, exist_ok=True)
        self.config = directory / "mosquitto.conf"
        # `user`: as root, mosquitto would switch to the `mosquitto` user, who cannot read
        # the test's files (a no-op for anyone else)
        self.config.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\n"
                               f"persistence false\nuser {getpass.getuser()}\n{extra}")
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"mqtt://127.0.0.1:{self.port}"

    def start(self) -> None:
        self.proc = subprocess.Popen([MOSQUITTO, "-c", str(self.config)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

        def listening() -> bool:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return True
            except OSError:
                return False
        wait_for(listening, 10, "mosquitto to listen")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(5)
        self.proc = None


class Subscriber:
    """mosquitto_sub on some topics, every message kept with its arrival time and retain flag."""

    def __init__(self, port: int, *topics: str) -> None:
        assert MOSQUITTO_SUB is not None
        args = [MOSQUITTO_SUB, "-h", "127.0.0.1", "-p", str(port), "-F", "%r %t %p", "-q", "1"]
        for t in topics:
            args += ["-t", t]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
        self.messages: list[tuple[float, bool, str, str]] = []  # time, retained, topic, payload
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            retained, topic, payload = line.rstrip("\n").split(" ", 2)
            self.messages.append((time.monotonic(), retained == "1", topic, payload))

    def on(self, topic: str) -> list[tuple[float, bool, str, str]]:
        return [m for m in list(self.messages) if m[2] == topic]

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(5)


class Tool:
    """A host tool as a child process, its stderr and stdout collected line by line."""

    def __init__(self, module: str, *args: str) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"}
        self.proc = subprocess.Popen([sys.executable, "-m", module, *args], cwd=ROOT, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        self.lines: list[str] = []  # stderr: notes, errors
        self.out_lines: list[str] = []  # stdout: estimates (unless --quiet) and the summary
        self._threads = [threading.Thread(target=self._read, args=(stream, into), daemon=True)
                         for stream, into in ((self.proc.stderr, self.lines),
                                              (self.proc.stdout, self.out_lines))]
        for thread in self._threads:
            thread.start()

    @staticmethod
    def _read(stream: object, into: list[str]) -> None:
        for line in stream:  # type: ignore[attr-defined]
            into.append(line.rstrip("\n"))

    @property
    def stderr(self) -> str:
        return "\n".join(self.lines)

    @property
    def stdout(self) -> str:
        return "\n".join(self.out_lines)

    def web_url(self, timeout: float = 60) -> str:
        def find() -> str | None:
            if self.proc.poll() is not None:
                raise AssertionError(f"exited {self.proc.returncode}:\n{self.stderr}")
            m = re.search(r"web view: (http://\S+)", self.stderr)
            return m.group(1) if m else None
        return wait_for(find, timeout, "the web view's address")

    def interrupt(self, timeout: float = 20) -> int:
        """Ctrl-C and wait for the summary."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        rc = self.proc.wait(timeout)
        for thread in self._threads:
            thread.join(5)
        return rc

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)


class Browser:
    """Headless Chromium with one page, driven over the DevTools protocol."""

    def __init__(self, width: int = 1050, height: int = 1000, *extra: str) -> None:
        assert CHROMIUM is not None
        # Chromium's helper processes can still write the profile as it exits.
        self._profile = tempfile.TemporaryDirectory(prefix="chromium-",
                                                    ignore_cleanup_errors=True)
        self.proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-dev-shm-usage", "--remote-debugging-port=0",
             f"--user-data-dir={self._profile.name}", f"--window-size={width},{height}",
             *extra, "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        assert self.proc.stderr is not None
        browser_ws = None
        deadline = time.monotonic() + 60
        while browser_ws is None and time.monotonic() < deadline:
            line = self.proc.stderr.readline()
            if not line and self.proc.poll() is not None:
                raise AssertionError("chromium exited before listening")
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            browser_ws = m.group(1) if m else None
        assert browser_ws, "chromium printed no DevTools address"
        threading.Thread(target=self.proc.stderr.read, daemon=True).start()  # drain
        self._http = re.sub(r"^ws://([^/]+)/.*$", r"http://\1", browser_ws)
        self._loop = asyncio.new_event_loop()
        self._session: aiohttp.ClientSession | None = None
        self._ws: aiohttp.ClientWebSocketResponse | None = None
        self._id = 0
        self._run(self._attach())

    def _run(self, coro: Any) -> Any:
        return self._loop.run_until_complete(coro)

    async def _attach(self) -> None:
        self._session = aiohttp.ClientSession()
        async with self._session.get(f"{self._http}/json/list") as r:
            pages = [t for t in await r.json() if t["type"] == "page"]
        self._ws = await self._session.ws_connect(pages[0]["webSocketDebuggerUrl"],
                                                  max_msg_size=0)

    async def _call(self, method: str, **params: Any) -> dict[str, Any]:
        assert self._ws is not None
        self._id += 1
        ident = self._id
        await self._ws.send_str(json.dumps({"id": ident, "method": method, "params": params}))
        while True:
            msg = json.loads((await self._ws.receive()).data)
            if msg.get("id") == ident:
                if "error" in msg:
                    raise AssertionError(f"{method}: {msg['error']}")
                return msg["result"]

    def open(self, url: str) -> None:
        self._run(self._call("Page.navigate", url=url))

    def eval(self, expression: str) -> Any:
        result = self._run(self._call("Runtime.evaluate", expression=expression,
                                      returnByValue=True))
        return result["result"].get("value")

    def screenshot(self, path: Path) -> None:
        data = self._run(self._call("Page.captureScreenshot", format="png"))["data"]
        path.write_bytes(base64.b64decode(data))

    def close(self) -> None:
        async def shut() -> None:
            if self._ws is not None:
                await self._ws.close()
            if self._session is not None:
                await self._session.close()
        self._run(shut())
        self._loop.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self._profile.cleanup()


# What the page shows for each target: {site: {target: [distance text, t_s]}}
PAGE_TARGETS_JS = """(() => {
  const out = {};
  for (const row of document.querySelectorAll('tr[data-target]')) {
    const site = row.getAttribute('data-site');
    out[site] = out[site] || {};
    out[site][row.getAttribute('data-target')] =
      [row.querySelector('td.distance').textContent, Number(row.getAttribute('data-t'))];
  }
  return out;
})()"""


if __name__ == "__main__":
    url, out = sys.argv[1], Path(sys.argv[2])
    b = Browser()
    try:
        b.open(url)
        time.sleep(float(sys.argv[3]) if len(sys.argv) > 3 else 8.0)
        b.screenshot(out)
    finally:
        b.close()
