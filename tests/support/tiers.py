"""The marks that place a test in the suite's tiers (docs/testing.md).

- `pytest.mark.slow`: more than a few seconds on the 2-core machine; `make check`
  leaves it out, `make test` runs it.
- `REALTIME`: the test's outcome depends on wall-clock pacing (a pty fed at a speed, a
  tick deadline, a broker outage of so many seconds). `make pytest` runs the suite on
  pytest-xdist's workers with `--dist loadgroup`, which keeps every test of one
  xdist_group on one worker, one after another: these never compete with each other,
  only with one worker's other tests.
"""

from __future__ import annotations

import pytest

REALTIME = pytest.mark.xdist_group("realtime")
