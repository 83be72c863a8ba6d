"""Heading statistics (host.sim.heading_stats): the same regressions for real and
simulated sessions, checked on series whose heading term is known."""

from pathlib import Path

import numpy as np
import pytest

from host.core.session import TickTable, load_session
from host.sim.generate import simulate
from host.sim.heading_stats import BANDS, harmonics, heading_stats, smooth_field
from host.sim.scenario import load_scenario
from host.sim.session_files import write_sim_session
from host.sim.stats import filtered_distance, format_stats, session_stats


def lane_table(heading_db: float, seed: int = 0) -> tuple[TickTable, np.ndarray]:
    """A robot driving up and down lanes x = -1..1 towards and away from a WAP at
    (0, 2): path loss = 18 log10 d + heading_db cos(heading) + noise, 0.12 s rows."""
    rng = np.random.default_rng(seed)
    t = np.arange(30000) * 0.12
    phase = (t / 60.0) % 2.0  # one pass a minute, up then down
    up = phase < 1.0
    y = np.where(up, -1.0 + 2.0 * phase, 3.0 - 2.0 * phase)
    x = np.repeat(np.linspace(-1.0, 1.0, 7), len(t) // 7 + 1)[: len(t)]
    heading = np.where(up, 90.0, -90.0) + rng.normal(0.0, 2.0, len(t))
    d = np.hypot(x, y - 2.0)
    loss = 40.0 + 18.0 * np.log10(d) + heading_db * np.sin(np.radians(heading)) \
        + rng.normal(0.0, 1.0, len(t))
    table = TickTable(t_s=t, node_ids=(0,), rssi_dbm=(-loss)[:, None].astype(np.float32),
                      age_s=np.zeros((len(t), 1), np.float32), distance_m=d, x_m=x, y_m=y)
    return table, heading


def test_a_known_heading_term_is_measured_and_its_lag_removed():
    table, heading = lane_table(3.0)
    h = heading_stats(table, heading, 0, filtered_distance(table.distance_m))
    assert h.moving and h.rows == len(table)
    # The term is a square wave of +-3 dB in step with the direction: std 3 dB.
    assert h.heading_std_db == pytest.approx(3.0, abs=0.15)
    assert h.r2_heading > h.r2_distance + 0.2
    assert h.r2_both >= max(h.r2_heading, h.r2_field) - 1e-9
    # In step with the direction of travel, the term makes the RSSI run ahead of the
    # camera; without it the RSSI is in step.
    assert abs(h.lag_s) > 5 and abs(h.lag_after_s) <= 2
    assert [k for k in h.outside() if not k.startswith("heading_gain")] == []  # noise-free


def test_no_heading_term_measures_none():
    table, heading = lane_table(0.0)
    h = heading_stats(table, heading, 0, filtered_distance(table.distance_m))
    assert h.heading_std_db < 0.2 and h.r2_heading - h.r2_distance < 0.01
    assert abs(h.lag_after_s) <= 2
    assert "heading_std_db" in " ".join(h.outside())  # below the moving-session band


def test_the_design_blocks():
    assert harmonics(np.array([0.0, 90.0])).shape == (2, 6)
    assert smooth_field(np.arange(5.0), np.arange(5.0)).shape == (5, 14)  # degree 4: 14 terms
    assert BANDS["abs_lag_after_s"] == (0.0, 12.0)


@pytest.mark.slow
def test_a_simulated_session_carries_its_heading_through_camera_csv(tmp_path: Path):
    result = simulate(load_scenario(), day_index=0, minutes=20.0, seed=1)
    in_memory = session_stats(_session(result), 0.12,
                              camera=(result.camera.t_s, result.camera.heading_deg))
    on_disk = session_stats(load_session(write_sim_session(result, tmp_path / "s")), 0.12)
    assert on_disk.heading is not None and in_memory.heading is not None
    # camera.csv keeps 4 decimals: the same figures to well within their printed digits
    assert on_disk.heading.heading_std_db == pytest.approx(in_memory.heading.heading_std_db,
                                                           abs=0.01)
    assert on_disk.heading.lag_after_s == in_memory.heading.lag_after_s
    assert "heading (" in format_stats(on_disk)


def _session(result):
    from host.core.session import Session
    return Session(Path("."), result.meta, result.ticks)


@pytest.mark.slow
def test_a_raw_log_of_a_simulated_session_gives_the_simulated_figures(tmp_path: Path):
    """The same statistics through the authors' raw-log format: a simulated session
    written as their log (x, y cm, angle, T, the five pairs in a shuffled order),
    imported, gives the figures of the simulated session itself."""
    from host.core.sankhe2019 import import_any
    from host.sim.stats import resample

    result = simulate(load_scenario(), day_index=0, minutes=20.0, seed=3)
    grid = resample(result.ticks, 0.12)
    seen = np.isfinite(result.camera.heading_deg)
    angle = np.interp(grid.t_s, result.camera.t_s[seen],
                      np.unwrap(result.camera.heading_deg[seen], period=360.0))
    rng = np.random.default_rng(0)
    lines = ["x,y,angle,ID,dt,T," + ",".join(f"obj{i},rssi{i}" for i in range(5))]
    for k in range(len(grid)):
        if not np.isfinite(grid.x_m[k]) or np.isnan(grid.rssi_dbm[k]).any():
            continue
        order = rng.permutation(5)
        pairs = ",".join(f"{i},{-grid.rssi_dbm[k, i]:.0f}" for i in order)
        lines.append(f"{100 * grid.x_m[k]:.2f},{100 * grid.y_m[k]:.2f},{angle[k]:.2f},1,0.12,"
                     f"{grid.t_s[k]:.2f},{pairs}")
    log = tmp_path / "sim_raw.csv"
    log.write_text("\n".join(lines) + "\n")
    imported = session_stats(load_session(import_any(log, tmp_path / "s").sessions[0][0]))
    simulated = session_stats(_session(result), 0.12,
                              camera=(result.camera.t_s, result.camera.heading_deg))
    a, b = imported.heading, simulated.heading
    assert a is not None and b is not None and a.moving and b.moving
    for stat in ("r2_distance", "r2_heading", "r2_field", "r2_both"):
        assert getattr(a, stat) == pytest.approx(getattr(b, stat), abs=0.03), stat
    assert a.heading_std_db == pytest.approx(b.heading_std_db, abs=0.15)
    assert abs(a.lag_s - b.lag_s) <= 2.5 and abs(a.lag_after_s - b.lag_after_s) <= 2.5
