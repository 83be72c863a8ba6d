"""What the test modules share: fixtures built on the helpers in tests/support/ (no test
module imports another). The tiers (docs/testing.md): `make check` runs the fast tier,
`pytest -m "not slow"`, in one process; `make test` runs every test on pytest-xdist's
workers, the tests marked REALTIME (tests/support/tiers.py) one after another on one of
them. A test that takes more than a few seconds on the 2-core machine (training, the
SIL, subprocesses, real brokers and browsers) is marked `@pytest.mark.slow`.
pytest-timeout (pyproject.toml) ends a hung test instead of the run.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from support.export_model import tiny_model


@pytest.fixture(scope="session")
def model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained and exported model, built once per run (shared by xdist's workers)."""
    return tiny_model(tmp_path_factory)
