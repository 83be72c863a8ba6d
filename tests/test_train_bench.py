"""The training benchmark runs and labels a short run as extrapolated (no timing asserted)."""

from __future__ import annotations

import pytest

from host.bench.train import main

pytestmark = pytest.mark.slow  # the training benchmark


def test_short_benchmark_prints_an_extrapolated_table(capsys: pytest.CaptureFixture) -> None:
    assert main(["--models", "fcn", "--iterations", "2", "--batch-size", "32",
                 "--threads", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].split()[:3] == ["model", "iters", "batch"]
    row = out[2].split()
    assert row[0] == "fcn" and row[1] == "2" and "extrapolated" in row
