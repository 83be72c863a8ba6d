"""A synthetic session directory, written as host.collect would have."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from host.core.sankhe2019 import layout_nodes
from host.core.session import Point, SessionMeta, TickTable, write_meta, write_ticks


def write_synthetic_session(directory: Path, n_ticks: int = 600, seed: int = 0,
                            tick_s: float = 0.12) -> Path:
    rng = np.random.default_rng(seed)
    t = np.arange(n_ticks) * tick_s
    d = 2.0 + 0.9 * np.sin(2 * np.pi * t / 40.0)
    rssi = np.empty((n_ticks, 5), np.float32)
    rssi[:, 0] = -40 - 20 * np.log10(d) + rng.normal(0, 1.0, n_ticks)
    rssi[:, 1:] = -60 + rng.normal(0, 1.0, (n_ticks, 4))
    rssi = np.round(rssi)
    rssi[:3, 2] = np.nan  # node 2 reports late: those windows must be dropped
    table = TickTable(t_s=t, node_ids=(0, 1, 2, 3, 4), rssi_dbm=rssi,
                      age_s=np.zeros((n_ticks, 5), np.float32), distance_m=d,
                      x_m=np.full(n_ticks, np.nan), y_m=np.full(n_ticks, np.nan))
    meta = SessionMeta(name=directory.name, source="test", tick_s=tick_s,
                       wap=Point(0.0, 1.376), nodes=layout_nodes())
    write_meta(directory, meta)
    write_ticks(directory / "ticks.csv", table)
    return directory
