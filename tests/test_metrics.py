"""The paper's bin accuracy and E, and the cm errors with block-bootstrap intervals."""

from __future__ import annotations

import numpy as np
import pytest

from host.learning.dataset import DistanceBins
from host.learning.metrics import (
    WindowErrors,
    bin_accuracy,
    block_bootstrap,
    bootstrap_rows,
    median_and_p90,
    paper_e,
    score,
    summarise_errors,
)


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


@pytest.mark.parametrize("n", [1, 2, 3, 4, 10, 11, 12, 99, 100, 101, 1000, 1001])
def test_median_and_p90_are_numpys_to_the_last_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    for values in (rng.normal(size=n) * 37.0, np.round(rng.uniform(0, 9, n)),  # with ties
                   np.abs(rng.standard_cauchy(n)), np.full(n, 2.5)):
        got = median_and_p90(values)
        assert got == (float(np.median(values)), float(np.percentile(values, 90)))
    with_nan = rng.normal(size=n)
    with_nan[n // 2] = np.nan
    assert all(np.isnan(median_and_p90(with_nan)))


def test_the_resamples_do_not_depend_on_how_many_are_held_at_once() -> None:
    every = np.vstack(list(bootstrap_rows(1234, 100, 50, seed=3, chunk=50)))
    assert every.shape == (50, 1234)
    for chunk in (1, 7, 16):
        np.testing.assert_array_equal(np.vstack(list(bootstrap_rows(1234, 100, 50, 3, chunk))),
                                      every)


def _all_at_once(values, stat, block: int, n_boot: int, seed: int) -> tuple[float, float]:
    """The bootstrap as first written: every replicate's indices held at once."""
    n = len(values)
    rng = np.random.default_rng(seed)
    starts = rng.integers(0, n - block + 1, size=(n_boot, int(np.ceil(n / block))))
    idx = (starts[:, :, None] + np.arange(block)).reshape(n_boot, -1)[:, :n]
    stats = np.array([stat(values[i]) for i in idx])
    return float(np.percentile(stats, 2.5)), float(np.percentile(stats, 97.5))


def test_one_set_of_resamples_gives_each_metric_its_own_bootstrap() -> None:
    rng = np.random.default_rng(9)
    y = rng.uniform(0.2, 4.0, 3001)
    pred = np.round(y + rng.normal(0.0, 0.3, len(y)), 1)
    errors = WindowErrors.of(y, pred, DistanceBins.fit(y), pred - 0.3, pred + 0.3,
                             rng.uniform(0, 1, len(y)), 0.8)
    report = summarise_errors(errors, n_boot=100, seed=4)
    for got, values, stat in ((report.bin_accuracy, errors.hit, np.mean),
                              (report.mae_cm, errors.abs_cm, np.mean),
                              (report.median_cm, errors.abs_cm, np.median),
                              (report.p90_cm, errors.abs_cm, lambda v: np.percentile(v, 90)),
                              (report.interval_coverage, errors.covered, np.mean)):
        assert got is not None
        assert (got.value, got.lo, got.hi) == (float(stat(values)),
                                               *_all_at_once(values, stat, 100, 100, 4))
