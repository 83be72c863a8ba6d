"""What the test modules share: fixtures built on the helpers in tests/support/ (no test
module imports another). The tiers (docs/testing.md): `make check` runs the fast tier,
`pytest -m "not slow"`, in one process; `make test` runs every test on pytest-xdist's
workers, the tests listed in REALTIME (tests/support/tiers.py) one after another on one
of them. A test that takes more than a few seconds on the 2-core machine (training, the
SIL, subprocesses, real brokers and browsers) is marked `@pytest.mark.slow`.
pytest-timeout (pyproject.toml) ends a hung test instead of the run.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from support.export_model import tiny_model
from support.tiers import is_realtime


@pytest.fixture(scope="session")
def model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained and exported model, built once per run (shared by xdist's workers)."""
    return tiny_model(tmp_path_factory)



def pytest_xdist_make_scheduler(config: pytest.Config, log: object) -> object | None:
    """`--dist loadscope` (make pytest), with the REALTIME tests as one scope: a module's
    tests stay on one worker (its module-scoped fixtures are built once, not once per
    worker) and the tests that depend on wall-clock pacing run one after another on one
    worker. (xdist_group marks would say this, but pytest-xdist 3.8's loadgroup does not
    group under pytest 9.2: pytest-xdist issue 1386.)"""
    if config.getvalue("dist") != "loadscope":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class ModuleScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return "realtime" if is_realtime(nodeid) else nodeid.split("::", 1)[0]

    return ModuleScheduling(config, log)
