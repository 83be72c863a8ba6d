"""Where the firmware's software-in-the-loop binary is: one function for every caller.

The SIL (`make sil`) is the C++ firmware built for the host, so it runs as a program,
not as Python. `WIFI_DISTANCE_SIL` names it explicitly; otherwise it is the
repository's firmware/build/sil/rssi_sil (next to this checkout of the host package).
"""

from __future__ import annotations

import os
from pathlib import Path

from host.core.errors import WifiDistanceError

ENV_VAR = "WIFI_DISTANCE_SIL"
# The checkout this package was imported from: host/sim/ -> host/ -> the repository.
REPO = Path(__file__).resolve().parent.parent.parent
REPO_SIL = REPO / "firmware" / "build" / "sil" / "rssi_sil"


class SimulationError(WifiDistanceError, RuntimeError):
    """The simulator or the SIL binary failed or is missing (one-line message)."""


def sil_binary(explicit: Path | str | None = None) -> Path:
    """The rssi_sil executable: `explicit`, else $WIFI_DISTANCE_SIL, else the repository's
    build. Raises SimulationError saying how to get one when it is not there."""
    if explicit is not None:
        path, missing = Path(explicit), "no SIL binary there"
    elif os.environ.get(ENV_VAR):
        path, missing = Path(os.environ[ENV_VAR]), f"no SIL binary there (named by ${ENV_VAR})"
    else:
        path = REPO_SIL
        missing = f"the firmware SIL binary is not built (run `make sil`, or set {ENV_VAR})"
    if not path.is_file():
        raise SimulationError(f"{path}: {missing}")
    if not os.access(path, os.X_OK):
        raise SimulationError(f"{path}: the SIL binary is not executable")
    return path
