"""host.bench warmup end to end on a short simulated session (the simulator, the
firmware's SIL, the live estimator): its table counts the truth target's estimates by
phase, and a model whose window is the warm-up's second has no warm-up phase."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from host.bench.warmup import main

SIL = Path(__file__).resolve().parents[1] / "firmware" / "build" / "sil" / "rssi_sil"


@pytest.mark.slow  # a SIL session and a replay
@pytest.mark.skipif(not SIL.is_file(), reason="SIL binary not built (make sil)")
def test_the_warmup_bench_counts_estimates_by_phase(model_path: Path,
                                                    capsys: pytest.CaptureFixture[str]
                                                    ) -> None:
    assert main(["--onnx", str(model_path), "--sessions", "1", "--minutes", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "window 1 s; first estimate 1.00 s after the first tick" in out
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ")[1:]
            for line in out.splitlines() if line.startswith("| ") and "phase" not in line}
    assert rows["warming up, all"][0] == "0"  # a 1 s window is full when estimates start
    estimates, coverage = int(rows["after warm-up"][0]), float(rows["after warm-up"][1])
    assert 0.3 * 60 / 0.05 - 25 <= estimates <= 0.3 * 60 / 0.05 and 0 <= coverage <= 100


def test_the_warm_up_interval_grows_with_what_the_window_lacks() -> None:
    from host.runtime.warm_up import warm_up_interval

    lo, hi = np.array([1.0, 1.0, 0.5, 1.0]), np.array([2.0, 2.0, 3.9, 2.0])
    held = np.array([960, 480, 10, 1200])  # full, half, nearly empty, more than full
    new_lo, new_hi = warm_up_interval(lo, hi, held, 960, [0.2, 4.0], widen_m=1.0)
    assert np.allclose(new_lo, [1.0, 0.75, 0.2, 1.0])  # a quarter metre at half; clipped
    assert np.allclose(new_hi[:2], [2.0, 2.25]) and new_hi[2] == 4.0 and new_hi[3] == 2.0
