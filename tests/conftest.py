"""What the test modules share: fixtures built on the helpers in tests/support/ (no test
module imports another), and the tiers.

`make check` runs the fast tier (`pytest -m "not slow"`: lint plus it well under 90 s
on the 2-core machine); `make test` runs every test. A test that takes more than a few
seconds there (training, the SIL, subprocesses, real brokers and browsers) is marked
`@pytest.mark.slow`. pytest-timeout (pyproject.toml) ends a hung test instead of the run.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from support.export_model import tiny_model


@pytest.fixture(scope="session")
def model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained and exported model, built once per test session."""
    return tiny_model(tmp_path_factory)
