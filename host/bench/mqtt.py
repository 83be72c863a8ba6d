"""`python -m host.bench mqtt`: does a broker outage touch the 20 Hz tick?

Runs `host.infer` on the bundled demo recording in real time twice, as separate
processes: once with no live output (the baseline) and once with `--mqtt` to a
Mosquitto started here on a free loopback port, which is stopped for `--outage`
seconds (10 by default, the issue's acceptance run) mid-run and started again. A
paho subscriber counts the state messages before, during and after. The table
gives each run's tick time (p50, p99) and late ticks from host.infer's own
summary, and the MQTT run's gap and messages dropped while the broker was away.
Needs /usr/sbin/mosquitto (Debian's `mosquitto`).
"""

from __future__ import annotations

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
from pathlib import Path

import paho.mqtt.client as mqtt
from paho.mqtt.enums import CallbackAPIVersion

from host.bench.infer import _load_text, machine
from host.core.cli import make_parser, report_error

TOOL = "host.bench mqtt"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Broker:
    def __init__(self, directory: Path, binary: str) -> None:
        self.port = _free_port()
        self.conf = directory / "mosquitto.conf"
        self.conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\n")
        self.binary = binary
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        self.proc = subprocess.Popen([self.binary, "-c", str(self.conf)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(100):
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError("mosquitto did not start")

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.terminate()
            self.proc.wait(5)
            self.proc = None


def _infer(args: list[str]) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "host.infer", "--quiet", *args],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            env=env)


def _ticks(stderr: str) -> tuple[float, float, int]:
    m = re.search(r"tick time p50 ([\d.]+) ms, p99 ([\d.]+) ms .*?; (\d+) late ticks", stderr)
    if not m:
        raise RuntimeError("host.infer printed no tick summary:\n" + stderr)
    return float(m.group(1)), float(m.group(2)), int(m.group(3))


def _stop(proc: subprocess.Popen[str]) -> str:
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    return err


def main(argv: list[str]) -> int:
    p = make_parser(TOOL, __doc__)
    p.add_argument("--outage", type=float, default=10.0, help="seconds the broker is down")
    p.add_argument("--before", type=float, default=8.0,
                   help="seconds of publishing before the outage")
    p.add_argument("--after", type=float, default=10.0, help="seconds after the restart")
    p.add_argument("--rate", type=float, default=2.0, help="--mqtt-rate")
    args = p.parse_args(argv)
    binary = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
    if not os.path.exists(binary):
        report_error(TOOL, "mosquitto not found (apt-get install mosquitto)")
        return 2
    total = args.before + args.outage + args.after
    print(f"machine: {machine()}")
    print("load average before: " + _load_text())
    print(f"demo recording in real time, {total:.0f} s per run; broker down "
          f"{args.outage:.0f} s after {args.before:.0f} s; --mqtt-rate {args.rate:g}\n")

    base = _infer([])
    time.sleep(total + 3)  # model load included, as in the MQTT run
    base_p50, base_p99, base_late = _ticks(_stop(base))

    with tempfile.TemporaryDirectory(prefix="bench-mqtt-") as tmp:
        broker = _Broker(Path(tmp), binary)
        broker.start()
        arrivals: list[float] = []
        sub = mqtt.Client(CallbackAPIVersion.VERSION2)
        sub.on_connect = lambda c, *_: c.subscribe("wifi-distance/+/+/state")
        sub.on_message = lambda *_: arrivals.append(time.monotonic())
        sub.reconnect_delay_set(1, 1)
        sub.connect_async("127.0.0.1", broker.port)
        sub.loop_start()
        proc = _infer(["--mqtt", f"mqtt://127.0.0.1:{broker.port}", "--mqtt-rate",
                       str(args.rate)])
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(proc.stderr or []), daemon=True)
        reader.start()
        while not arrivals and proc.poll() is None:
            time.sleep(0.05)
        time.sleep(args.before)
        down = time.monotonic()
        broker.stop()
        time.sleep(args.outage)
        broker.start()
        up = time.monotonic()
        time.sleep(args.after)
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
        reader.join(5)
        sub.loop_stop()
        broker.stop()
    err = "".join(lines)
    p50, p99, late = _ticks(err)
    resumed = [t for t in arrivals if t > up]
    before = [t for t in arrivals if t < down]
    dropped = re.search(r"(\d+) dropped while the broker was away", err)
    reconnect = re.search(r"reconnected to \S+ after ([\d.]+) s", err)
    print(f"| {'run':<36} | {'tick p50 ms':>11} | {'tick p99 ms':>11} | {'late ticks':>10} |")
    print(f"|{'-' * 38}|{'-' * 13}|{'-' * 13}|{'-' * 12}|")
    print(f"| {'no live output (baseline)':<36} | {base_p50:>11.2f} | {base_p99:>11.2f} | "
          f"{base_late:>10} |")
    print(f"| {'--mqtt, broker down ' + format(args.outage, '.0f') + ' s':<36} | {p50:>11.2f} | "
          f"{p99:>11.2f} | {late:>10} |")
    print()
    rate_before = (len(before) - 1) / (before[-1] - before[0]) if len(before) > 1 else 0.0
    print(json.dumps({
        "states_before_outage": len(before), "state_rate_before_hz": round(rate_before, 2),
        "states_after_restart": len(resumed),
        "first_state_after_restart_s": round(resumed[0] - up, 2) if resumed else None,
        "host.infer_reconnected_after_s": float(reconnect.group(1)) if reconnect else None,
        "dropped_while_away": int(dropped.group(1)) if dropped else None}, indent=1))
    print("load average after: " + _load_text())
    ok = bool(resumed) and p99 < 50.0
    print("PASS: publishing resumed and p99 tick time < 50 ms" if ok else "FAIL")
    return 0 if ok else 1
