"""The simulator-plus-SIL recording as a library call, and where the SIL binary is found."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from host.sim.__main__ import main as sim_main
from host.sim.sil_binary import ENV_VAR, REPO_SIL, SimulationError, sil_binary
from host.sim.sil_recording import simulate_recording, simulate_session

pytestmark = pytest.mark.slow  # the firmware SIL build


def test_the_sil_binary_comes_from_the_environment_else_the_repository(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fake = tmp_path / "rssi_sil"
    monkeypatch.setenv(ENV_VAR, str(fake))
    with pytest.raises(SimulationError, match=rf"rssi_sil: no SIL binary there .*\${ENV_VAR}"):
        sil_binary()
    fake.write_text("#!/bin/sh\n")
    with pytest.raises(SimulationError, match="not executable"):
        sil_binary()
    fake.chmod(0o755)
    assert sil_binary() == fake
    other = tmp_path / "other_sil"
    other.write_text("#!/bin/sh\n")
    other.chmod(0o755)
    assert sil_binary(other) == other  # an explicit path wins over the environment
    monkeypatch.delenv(ENV_VAR)
    if not REPO_SIL.is_file():
        with pytest.raises(SimulationError, match="make sil"):
            sil_binary()
    else:
        assert sil_binary() == REPO_SIL


def test_an_explicit_binary_that_is_missing_is_a_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(SimulationError, match=r"nothing: no SIL binary there$"):
        sil_binary(tmp_path / "nothing")
    with pytest.raises(SimulationError, match="no SIL binary there"):
        simulate_recording(tmp_path / "rec", day=0, minutes=0.1, seed=1, sil=tmp_path / "x")
    assert not (tmp_path / "rec").exists()  # checked before any simulation


def test_simulate_session_writes_what_host_sim_session_writes(tmp_path: Path) -> None:
    assert sim_main(["session", "--out", str(tmp_path / "cli" / "s"), "--day", "2",
                     "--minutes", "0.2", "--seed", "5", "--targets", "1"]) == 0
    simulate_session(tmp_path / "lib" / "s", day=2, minutes=0.2, seed=5, extra_targets=1)
    cli = sorted((tmp_path / "cli" / "s").iterdir())
    lib = sorted((tmp_path / "lib" / "s").iterdir())
    assert [p.name for p in cli] == [p.name for p in lib] and "truth_5.csv" in os.listdir(
        tmp_path / "lib" / "s")
    for a, b in zip(cli, lib, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name
