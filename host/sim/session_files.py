"""Writing a simulated session to disk: the session format plus traces and truth.

Besides what `host.collect` writes (session.json, ticks.csv, camera.csv), a
simulated session carries traces.csv (per node, the value WiFi.RSSI() returns
from t_s on, one row per heard beacon: the firmware SIL's input) and
truth.csv (the exact robot position on every tick; truth_<id>.csv for extra
targets). Fixed number formats keep files byte-identical for the same seed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from host.core.camera_file import write_camera
from host.core.session import CAMERA_FILE, TICKS_FILE, write_meta, write_ticks
from host.sim.generate import SimResult, camera_samples

TRACES_FILE = "traces.csv"
TRUTH_FILE = "truth.csv"


def truth_file_name(target_id: int, main_target: int) -> str:
    return TRUTH_FILE if target_id == main_target else f"truth_{target_id}.csv"


def write_traces(path: Path, result: SimResult) -> int:
    """All nodes' beacon traces merged in time order; returns the number of rows."""
    t = np.concatenate([tr.t_s for tr in result.traces.values()])
    node = np.concatenate([np.full(len(tr.t_s), nid) for nid, tr in result.traces.items()])
    value = np.concatenate([tr.rssi for tr in result.traces.values()])
    order = np.lexsort((node, t))
    lines = [f"{t[i]:.4f},{node[i]},{value[i]}" for i in order]
    path.write_text("t_s,node_id,rssi_dbm\n" + "\n".join(lines) + "\n")
    return len(lines)


def write_truth(path: Path, t_s: np.ndarray, xy: np.ndarray) -> None:
    lines = [f"{t:.4f},{x:.5f},{y:.5f}" for t, x, y in zip(t_s, xy[:, 0], xy[:, 1], strict=True)]
    path.write_text("t_s,x_m,y_m\n" + "\n".join(lines) + "\n")


def write_sim_session(result: SimResult, out_dir: Path | str) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_meta(out, result.meta)
    write_ticks(out / TICKS_FILE, result.ticks)
    write_camera(out / CAMERA_FILE, camera_samples(result.camera))
    write_traces(out / TRACES_FILE, result)
    main = int(result.meta.extra["truth_target"])
    for target_id, xy in result.truth_xy.items():
        write_truth(out / truth_file_name(target_id, main), result.truth_t, xy)
    return out
