"""The paper's bin accuracy and E, and the cm errors with block-bootstrap intervals."""

from __future__ import annotations

import numpy as np
import pytest

from host.learning.dataset import DistanceBins
from host.learning.metrics import bin_accuracy, block_bootstrap, paper_e, score


def test_paper_metrics_by_hand() -> None:
    true_bin = np.array([0, 1, 2, 3])
    pred_bin = np.array([0, 1, 4, 3])
    assert bin_accuracy(true_bin, pred_bin) == 0.75
    # E = mean(|x - y| * l + l / 2) with l = 11.73: (3 * 5.865 + 2 * 11.73 + 5.865) / 4
    assert paper_e(true_bin, pred_bin, 11.73) == pytest.approx((4 * 5.865 + 23.46) / 4)


def test_score_of_perfect_and_of_offset_predictions() -> None:
    bins = DistanceBins.fit(np.array([1.0, 4.0]), 30)  # 10 cm bins
    y = np.linspace(1.0, 3.99, 400)
    perfect = score(y, bins.centre(bins.label(y)), bins)
    assert perfect.bin_accuracy.value == 1.0
    assert perfect.e_cm.value == pytest.approx(5.0)
    assert perfect.mae_cm.value <= 5.0 + 1e-9
    off = score(y, y + 0.25, bins)
    assert off.mae_cm.value == pytest.approx(25.0)
    assert off.median_cm.value == pytest.approx(25.0)
    assert off.bin_accuracy.value < 0.1
    assert off.bin_width_cm == pytest.approx(10.0)


def test_block_bootstrap_interval_brackets_the_value_and_is_seeded() -> None:
    rng = np.random.default_rng(0)
    v = np.repeat(rng.normal(10, 2, 40), 25)  # strongly autocorrelated: runs of 25
    lo, hi = block_bootstrap(v, np.mean, block=50, n_boot=300, seed=1)
    assert lo < v.mean() < hi
    assert (lo, hi) == block_bootstrap(v, np.mean, block=50, n_boot=300, seed=1)
    # blocks respect the autocorrelation: a 1-sample "block" gives a far narrower interval
    lo1, hi1 = block_bootstrap(v, np.mean, block=1, n_boot=300, seed=1)
    assert (hi1 - lo1) < 0.6 * (hi - lo)
