"""The default simulated session against the authors' three real sessions.

Every calibration statistic (RSSI std, share of rows that change, correlation
with distance, lag-1 autocorrelation), measured at each real session's row
interval, must lie inside the real sessions' [min, max] widened by 20 % of the
span (pooled by role: target, references), as issue 5 accepts it.
"""

from pathlib import Path

import pytest

from host.core.sankhe2019 import import_sankhe2019
from host.core.session import load_session
from host.sim.__main__ import DEFAULT_MINUTES
from host.sim.generate import simulate
from host.sim.scenario import load_scenario
from host.sim.session_files import write_sim_session
from host.sim.stats import check_against, session_stats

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


def test_real_sessions_have_the_intervals_the_readme_states(real_stats):
    intervals = sorted(round(s.row_interval_s, 2) for s in real_stats)
    assert intervals[0] == pytest.approx(0.12, abs=0.01)
    assert intervals[-1] == pytest.approx(1.0, abs=0.06)


def test_default_session_lies_inside_the_real_bands(real_stats, tmp_path):
    result = simulate(load_scenario(), day_index=0, minutes=DEFAULT_MINUTES, seed=0)
    sim = load_session(write_sim_session(result, tmp_path / "sim"))
    checks = check_against(sim, real_stats)
    assert len(checks) == 2 * 5 * 4  # two real intervals, five nodes, four statistics
    outside = [f"node {c.node_id} {c.stat} @ {c.interval_s} s = {c.value:.3f} "
               f"not in [{c.low:.3f}, {c.high:.3f}]" for c in checks if not c.ok]
    assert not outside, "; ".join(outside)
