"""The calibration statistics (host.sim.stats) on real and simulated sessions.

Per session, never pooled: the target link's distance correlation and fitted
path-loss exponent, the distance half-life and range, per-node RSSI statistics
at the real 0.12 s row interval. The full days x seeds sweep is a report
(`python -m host.sim report`), not a test; here two default sessions must have
the path-loss law of the real recordings (issue 12's acceptance bands) and the
authors' pace.
"""

from pathlib import Path

import numpy as np
import pytest

from host.core.sankhe2019 import import_sankhe2019
from host.core.session import TickTable, load_session
from host.sim.__main__ import DEFAULT_MINUTES
from host.sim.generate import simulate
from host.sim.scenario import load_scenario
from host.sim.session_files import write_sim_session
from host.sim.stats import ACCEPTANCE, bands, check_against, link_stats, session_stats

REAL_DIR = Path(__file__).resolve().parents[1] / "../shared/datasets/sankhe2019"
REAL_FILES = ("31-05_2_sorted.csv", "31-05_3_sorted.csv", "pos1_sorted.csv")


@pytest.fixture(scope="module")
def real_stats(tmp_path_factory):
    if not all((REAL_DIR / f).is_file() for f in REAL_FILES):
        pytest.skip(f"the authors' sessions are not at {REAL_DIR.resolve()} "
                    "(only the evaluation machines have ../shared/datasets/sankhe2019)")
    root = tmp_path_factory.mktemp("real")
    return [session_stats(load_session(import_sankhe2019(REAL_DIR / f, root / f[:-4])))
            for f in REAL_FILES]


@pytest.mark.slow
def test_real_sessions_have_the_intervals_the_readme_states(real_stats):
    """Rows spaced at the true mean step (0.220, 0.216, 1.28 s), grouped by the nominal
    (median) one, and every figure in seconds labelled approximate."""
    assert sorted(round(s.row_interval_s, 2) for s in real_stats) == [0.22, 0.22, 1.28]
    nominal = sorted(round(s.grouping_interval_s, 2) for s in real_stats)
    assert nominal[0] == pytest.approx(0.12, abs=0.01)
    assert nominal[-1] == pytest.approx(1.0, abs=0.06)
    assert all(s.approximate_times for s in real_stats)


def test_link_statistics_recover_a_known_law_without_real_data():
    rng = np.random.default_rng(0)
    t = np.arange(6000) * 0.12
    d = 2.0 + 0.9 * np.sin(2 * np.pi * t / 120.0)  # a sweep every two minutes
    rssi = -45.0 - 10 * 1.8 * np.log10(d) + rng.normal(0.0, 1.0, len(t))
    table = TickTable(t_s=t, node_ids=(0,), rssi_dbm=rssi[:, None].astype(np.float32),
                      age_s=np.zeros((len(t), 1), np.float32), distance_m=d,
                      x_m=np.zeros(len(t)), y_m=np.zeros(len(t)))
    k = link_stats(table, 0)
    assert k.exponent == pytest.approx(1.8, abs=0.05)
    assert k.link_corr > 0.8
    assert k.half_life_s == pytest.approx(20.0, abs=1.0)  # cos(2 pi tau / 120 s) = 0.5
    assert k.distance_lo_m == pytest.approx(1.1, abs=0.02)
    inverted = TickTable(t_s=t, node_ids=(0,), rssi_dbm=(-rssi[:, None] - 110).astype(np.float32),
                         age_s=table.age_s, distance_m=d, x_m=table.x_m, y_m=table.y_m)
    assert link_stats(inverted, 0).exponent < 0  # a law with the wrong sign shows as one


def test_real_sessions_show_the_path_loss_law(real_stats):
    for s in real_stats:
        assert 0.25 < s.link.link_corr < 0.55, s.name
        assert 1.4 < s.link.exponent < 2.2, s.name
    fast = [s for s in real_stats if abs(s.grouping_interval_s - 0.12) < 0.01]
    assert len(fast) == 2
    assert all(60 < s.link.half_life_s < 90 for s in fast)  # the authors' pace, true times


@pytest.mark.slow
@pytest.mark.parametrize("day, seed", [(0, 0), (3, 1)])
def test_default_sessions_have_the_real_law_and_pace(real_stats, tmp_path, day, seed):
    result = simulate(load_scenario(), day_index=day, minutes=DEFAULT_MINUTES, seed=seed)
    sim = load_session(write_sim_session(result, tmp_path / "sim"))
    checks = {c.stat: c for c in check_against(sim, real_stats) if c.role == "target"}
    for stat in (*ACCEPTANCE, "half_life_s", "distance_lo_m", "distance_hi_m", "std_db"):
        c = checks[stat]
        assert c.ok, f"{stat} = {c.value:.3f} not in [{c.low:.3f}, {c.high:.3f}]"
    assert bands(real_stats)[("target", "exponent")] == ACCEPTANCE["exponent"]


def _sweep_table(lag_s: float) -> TickTable:
    """A four-minute sweep (the authors' pace) whose path loss follows the distance `lag_s`
    later (> 0: behind)."""
    t = np.arange(8000) * 0.12
    d = 2.0 + 0.9 * np.sin(2 * np.pi * t / 240.0)
    seen = 2.0 + 0.9 * np.sin(2 * np.pi * (t - lag_s) / 240.0)
    rssi = (-45.0 - 18.0 * np.log10(seen)).astype(np.float32)
    return TickTable(t_s=t, node_ids=(0,), rssi_dbm=rssi[:, None],
                     age_s=np.zeros((len(t), 1), np.float32), distance_m=d,
                     x_m=np.zeros(len(t)), y_m=np.zeros(len(t)))


@pytest.mark.parametrize("lag_s", [-30.0, 0.0, 40.0])
def test_peak_lag_finds_an_rssi_ahead_of_or_behind_the_camera(lag_s):
    k = link_stats(_sweep_table(lag_s), 0)
    assert k.peak_lag_s == pytest.approx(lag_s, abs=2.0)
    assert k.peak_corr > 0.99
    if lag_s:  # in step the law shows fully at lag 0; out of step it does not
        assert k.link_corr < k.peak_corr - 0.05


def test_real_sessions_lead_and_lag_the_camera(real_stats):
    """31-05_2's target RSSI runs ahead of the camera, 31-05_3's behind (on their rows
    spaced evenly, about 60 and 76 s; on the raw logs' times 36 and 66 s, issue 22); a
    simulator with one heading term for every session gives one sign only."""
    fast = {s.name: s.link for s in real_stats if abs(s.grouping_interval_s - 0.12) < 0.01}
    assert len(fast) == 2
    lags = sorted(k.peak_lag_s for k in fast.values())
    assert lags[0] < -15 and lags[-1] > 15, lags
    assert all(k.peak_corr > k.link_corr + 0.1 for k in fast.values())


@pytest.mark.slow
def test_the_mount_turns_per_session_so_sessions_lead_and_lag():
    scenario = load_scenario()
    lags = [link_stats(simulate(scenario, day_index=0, minutes=20.0, seed=seed).ticks, 0
                       ).peak_lag_s for seed in range(6)]
    assert min(lags) < -5 and max(lags) > 5, lags
