"""pytest settings shared by the tests."""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: minutes, not seconds (the README's commands "
                                       "end to end); -m 'not slow' leaves them out")
