"""The realtime tier names tests that exist (a rename would drop them from it quietly)."""

from __future__ import annotations

import ast
from pathlib import Path

from support.tiers import REALTIME, is_realtime

ROOT = Path(__file__).resolve().parents[1]


def test_every_realtime_name_is_a_test_module_or_a_test_in_one() -> None:
    for name in REALTIME:
        path, _, test = name.partition("::")
        assert (ROOT / path).is_file(), name
        if test:
            tree = ast.parse((ROOT / path).read_text())
            names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
            assert test in names, name


def test_node_ids_are_matched_whole() -> None:
    assert is_realtime("tests/test_live_mqtt.py::test_tls_with_credentials")
    assert is_realtime("tests/test_secrets.py::"
                       "test_a_login_broker_every_way_and_no_output_shows_the_password")
    assert not is_realtime("tests/test_secrets.py::test_redact[mqtt://broker-mqtt://broker]")
    assert not is_realtime("tests/test_live_mqtt_extra.py::test_x")
    assert not is_realtime("tests/test_live_garbage.py::test_x")
