"""The release's independent jobs give the same files in worker processes as in one."""

from __future__ import annotations

from pathlib import Path

import pytest

from host.release.parallel import run_jobs
from host.release.recipe import SimSession
from host.release.shipped import simulate_sessions

pytestmark = pytest.mark.slow  # worker processes, each importing torch: 15 s a test


def _square_plus(a: int, b: int) -> int:
    return a * a + b


def test_jobs_return_in_order_from_workers_and_here() -> None:
    args = [(k, 10 * k) for k in range(5)]
    assert run_jobs(_square_plus, args, 2) == run_jobs(_square_plus, args, 1) == [
        k * k + 10 * k for k in range(5)]


def test_simulated_sessions_are_the_same_bytes_in_two_workers(tmp_path: Path) -> None:
    sessions = [SimSession(f"day{d}_s0", d, 0.2, 100 + d) for d in (0, 1, 2)]
    one = simulate_sessions(tmp_path / "one", sessions, jobs=1)
    two = simulate_sessions(tmp_path / "two", sessions, jobs=2)
    for a, b in zip(one, two, strict=True):
        files = sorted(p.name for p in a.iterdir())
        assert files == sorted(p.name for p in b.iterdir()) and "ticks.csv" in files
        for name in files:
            assert (a / name).read_bytes() == (b / name).read_bytes(), (a.name, name)
