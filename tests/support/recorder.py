"""host.collect run as a subprocess, and waiting for it to open its port."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from support.streams import PtyDevice

ROOT = Path(__file__).resolve().parents[2]  # the repository


def start_recorder(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "host.collect", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_port_open(device: PtyDevice, proc: subprocess.Popen, timeout_s: float = 15.0
                       ) -> None:
    """The recorder asks for HELLO as soon as it has the port open (pyserial flushes
    the input buffer on open, so bytes written before that would be lost, as with a
    real adapter)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if device.drain_input():
            return
        if proc.poll() is not None:
            raise AssertionError(f"recorder exited early: {proc.communicate()}")
        time.sleep(0.02)
    raise AssertionError("recorder never opened the port")
