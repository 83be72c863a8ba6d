"""Which tests run in which tier (docs/testing.md).

- `pytest.mark.slow`: more than a few seconds on the 2-core machine; `make check`
  leaves it out, `make test` runs it.
- `REALTIME`: the tests whose outcome depends on wall-clock pacing (a pty fed at a
  speed, a tick deadline, a broker outage of so many seconds). `make pytest` runs the
  suite on pytest-xdist's workers; tests/conftest.py's scheduler keeps all of these on
  one worker, one after another, so they never compete with each other, only with one
  other worker's tests. Named here by path (a module, or one test in it), since the
  scheduler sees node ids, not marks; tests/test_tiers.py checks each name exists.
"""

from __future__ import annotations

REALTIME = (
    "tests/test_collect_cli.py",
    "tests/test_collect_crash.py",
    "tests/test_collect_record.py",
    "tests/test_infer.py",
    "tests/test_live_heading_mqtt.py",
    "tests/test_live_mqtt.py",
    "tests/test_live_web.py",
    "tests/test_secrets.py::test_a_login_broker_every_way_and_no_output_shows_the_password",
)


def is_realtime(nodeid: str) -> bool:
    """Whether the test with this node id is one of REALTIME's."""
    return any(nodeid == name or nodeid.startswith((name + "::", name + "["))
               for name in REALTIME)
