"""The firmware's SIL binary for the tests: made (or found up to date) by `make sil`,
one test process at a time, since pytest-xdist's workers would otherwise compile over
a binary another test is running."""

from __future__ import annotations

import subprocess
from pathlib import Path

from filelock import FileLock

ROOT = Path(__file__).resolve().parents[2]  # the repository
FIRMWARE = ROOT / "firmware"
SIL = FIRMWARE / "build" / "sil" / "rssi_sil"


def build_sil() -> Path:
    """`make sil` (a no-op when the binary is newer than its sources); the binary."""
    SIL.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(SIL.parent / ".make-sil.lock")):
        subprocess.run(["make", "-s", "-C", str(FIRMWARE), "sil"], check=True,
                       capture_output=True)
    return SIL
