"""Simulated sessions at the authors' 0.12 s rows (docs/evaluation.md, "The heading in
training"): each `host.sim` session's 50 ms tick table sampled every 0.12 s (the row in
force, its age carried on), camera.csv (with the heading) as written.

    PYTHONPATH=. python docs/scripts/sim_rows.py OUT DAY:SEED [DAY:SEED ...] --minutes M
"""
import argparse
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np

from host.core.session import (
    CAMERA_FILE,
    TICKS_FILE,
    TickTable,
    load_session,
    write_meta,
    write_ticks,
)
from host.sim.generate import simulate
from host.sim.scenario import load_scenario
from host.sim.session_files import write_sim_session

ROW_S = 0.12

p = argparse.ArgumentParser()
p.add_argument("out", type=Path)
p.add_argument("runs", nargs="+")
p.add_argument("--minutes", type=float, default=15.0)
a = p.parse_args()
for run in a.runs:
    day, seed = (int(v) for v in run.split(":"))
    name = f"day{day}-seed{seed}"
    tmp = a.out / (name + ".50ms")
    write_sim_session(simulate(load_scenario(None), day, a.minutes, seed, name=name), tmp)
    s = load_session(tmp)
    tk = s.ticks
    rows_t = np.arange(0.0, tk.t_s[-1], ROW_S)
    src = np.searchsorted(tk.t_s, rows_t + 1e-9, side="right") - 1
    table = TickTable(rows_t, tk.node_ids, tk.rssi_dbm[src],
                      (tk.age_s[src] + (rows_t - tk.t_s[src])[:, None]).astype(np.float32),
                      tk.distance_m[src], tk.x_m[src], tk.y_m[src])
    out = a.out / name
    out.mkdir(parents=True, exist_ok=True)
    write_meta(out, replace(s.meta, tick_s=ROW_S))
    write_ticks(out / TICKS_FILE, table)
    shutil.copy(tmp / CAMERA_FILE, out / CAMERA_FILE)
    shutil.rmtree(tmp)
    print(out, len(rows_t), "rows")
