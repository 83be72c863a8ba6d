"""The paper's two metrics and the errors a user needs, with block-bootstrap intervals.

- bin accuracy: the fraction of test windows whose predicted bin is the true bin
  (what the paper calls its "5.85 cm confidence interval").
- E: the paper's average upper bound on the error, mean(|x - y| * l_bin + l_bin / 2)
  over test windows, x and y the true and predicted bin indices.
- MAE, median and 90th-percentile absolute error in cm, between the predicted
  distance (a bin centre, or a regression estimate) and the filtered camera distance.

- interval coverage: the fraction of test windows whose true distance lies inside the
  model's stated central interval (default 80 %); a calibrated model covers 80 %.
- ECE (expected calibration error): the stated probability of the chosen bin against
  how often the chosen bin is right, over 10 equal-width probability bins, weighted by
  their share of windows (0 = the probability means what it says).

Models without a distribution (the numpy baselines) have neither.

Test windows are autocorrelated in time, so an ordinary bootstrap would give far too
narrow intervals; the 95 % intervals here resample contiguous blocks of windows
(a moving-block bootstrap, blocks taken in time order within the test set).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from host.learning.dataset import DistanceBins

DEFAULT_BLOCK = 100  # windows per bootstrap block: ~12 s at 0.12 s ticks, > the error's memory
DEFAULT_BOOT = 500


@dataclass
class Interval:
    value: float
    lo: float
    hi: float

    def fmt(self, digits: int = 1) -> str:
        return f"{self.value:.{digits}f} [{self.lo:.{digits}f}, {self.hi:.{digits}f}]"


@dataclass
class Report:
    """Everything one model scored on one test set."""

    n: int
    bin_accuracy: Interval  # fraction 0..1
    e_cm: Interval  # the paper's average upper bound on the error
    mae_cm: Interval
    median_cm: Interval
    p90_cm: Interval
    bin_width_cm: float
    interval_coverage: Interval | None = None  # fraction 0..1 inside the stated interval
    ece: Interval | None = None  # expected calibration error of the chosen bin's probability
    interval: float | None = None  # the stated central interval (0.8 = 80 %)

    def to_dict(self) -> dict:
        return asdict(self)


def bin_accuracy(true_bin: np.ndarray, pred_bin: np.ndarray) -> float:
    return float(np.mean(np.asarray(true_bin) == np.asarray(pred_bin)))


def paper_e(true_bin: np.ndarray, pred_bin: np.ndarray, bin_width: float) -> float:
    """The paper's E: mean over windows of |x − y|·l_bin + l_bin/2 (units of bin_width)."""
    gap = np.abs(np.asarray(true_bin) - np.asarray(pred_bin))
    return float(np.mean(gap * bin_width + bin_width / 2))


ECE_BINS = 10


def expected_calibration_error(confidence: np.ndarray, hit: np.ndarray,
                               n_bins: int = ECE_BINS) -> float:
    """Σ_b (n_b / n)·|accuracy_b − mean confidence_b| over equal-width confidence bins."""
    conf, hit = np.asarray(confidence, float), np.asarray(hit, float)
    if len(conf) == 0:
        return float("nan")
    which = np.clip((conf * n_bins).astype(np.int64), 0, n_bins - 1)
    count = np.bincount(which, minlength=n_bins)
    gap = np.abs(np.bincount(which, hit, n_bins) - np.bincount(which, conf, n_bins))
    return float(gap.sum() / len(conf)) if count.sum() else float("nan")


# Replicates whose resample indices are held at once: a pooled summary of 1.6 M windows
# would otherwise hold 500 x 1.6 M indices (6.3 GB) for each of its statistics.
BOOT_CHUNK = 16

# A statistic of one resample: one value, or several read from the same resample.
Statistic = Callable[[np.ndarray], "float | tuple[float, ...]"]


def bootstrap_rows(n: int, block: int = DEFAULT_BLOCK, n_boot: int = DEFAULT_BOOT,
                   seed: int = 0, chunk: int = BOOT_CHUNK) -> Iterator[np.ndarray]:
    """The moving-block bootstrap's resamples of a sequence of n (n >= 1), as index rows
    `chunk` replicates at a time: every replicate's block starts are drawn first, so the
    rows are the same for any `chunk`."""
    block = max(1, min(block, n))
    n_blocks = int(np.ceil(n / block))
    starts = np.random.default_rng(seed).integers(0, n - block + 1, size=(n_boot, n_blocks))
    for first in range(0, n_boot, chunk):
        part = starts[first:first + chunk]
        yield (part[:, :, None] + np.arange(block)).reshape(len(part), -1)[:, :n]


def bootstrap_intervals(columns: Sequence[tuple[np.ndarray, Statistic]],
                        block: int = DEFAULT_BLOCK, n_boot: int = DEFAULT_BOOT,
                        seed: int = 0) -> list[tuple[float, float]]:
    """95 % intervals of several statistics, each of its own column of one sequence
    (columns of one length n >= 1), from one set of moving-block resamples: each
    resample is gathered once per column, and a statistic returning a tuple gives an
    interval per element, in the order given. Each is the interval block_bootstrap
    gives for that statistic alone."""
    n = len(columns[0][0])
    stats: list[list[tuple[float, ...]]] = [[] for _ in columns]
    for rows in bootstrap_rows(n, block, n_boot, seed):
        for i in rows:
            for out, (values, stat) in zip(stats, columns, strict=True):
                out.append(_as_tuple(stat(values[i])))
    intervals = []
    for out in stats:
        table = np.array(out)
        intervals += [(float(np.percentile(table[:, k], 2.5)),
                       float(np.percentile(table[:, k], 97.5))) for k in range(table.shape[1])]
    return intervals


def _as_tuple(value: float | tuple[float, ...]) -> tuple[float, ...]:
    return value if isinstance(value, tuple) else (value,)


def block_bootstrap(values: np.ndarray, stat, block: int = DEFAULT_BLOCK,
                    n_boot: int = DEFAULT_BOOT, seed: int = 0) -> tuple[float, float]:
    """95 % interval of stat(values) from a moving-block bootstrap over the sequence."""
    values = np.asarray(values)
    if len(values) == 0:
        return float("nan"), float("nan")
    return bootstrap_intervals([(values, stat)], block, n_boot, seed)[0]


def median_and_p90(values: np.ndarray) -> tuple[float, float]:
    """np.median(values) and np.percentile(values, 90) to the last bit, from one
    partition instead of two (the bootstrap's costliest step): an order statistic is
    the same value whichever selection finds it, and the arithmetic on the order
    statistics each needs is numpy's (its mean of the middle two; its linear method's
    virtual index and lerp). tests/test_metrics.py holds it to numpy's own."""
    x = np.asarray(values, dtype=np.float64)
    n = len(x)
    if n < 2 or not np.isfinite(x).all():
        return float(np.median(x)), float(np.percentile(x, 90))
    q = 90 / 100
    virtual = (n - 1) * q  # numpy's linear method's virtual index
    below = int(np.floor(virtual))
    above = min(below + 1, n - 1)
    half = n // 2
    middle = [half - 1, half] if n % 2 == 0 else [half]
    part = np.partition(x, sorted({*middle, below, above}))
    median = (part[half - 1] + part[half]) / 2.0 if n % 2 == 0 else part[half]
    a, b = part[below], part[above]
    gamma = virtual - below
    diff = b - a
    p90 = b - diff * (1 - gamma) if gamma >= 0.5 else a + diff * gamma
    return float(median), float(p90)


@dataclass
class WindowErrors:
    """Per-window errors of one test set, in time order (what the bootstrap resamples)."""

    hit: np.ndarray  # 1.0 where the predicted bin is the true bin
    e_cm: np.ndarray  # the paper's per-window upper bound |x - y|·l_bin + l_bin/2
    abs_cm: np.ndarray  # |predicted - true| distance
    bin_width_cm: np.ndarray
    # NaN where the predictor states no distribution (baselines):
    covered: np.ndarray | None = None  # 1.0 where the truth lies in the stated interval
    confidence: np.ndarray | None = None  # stated probability of the chosen bin
    interval: float | None = None

    @classmethod
    def of(cls, y_true_m: np.ndarray, y_pred_m: np.ndarray, bins: DistanceBins,
           lo_m: np.ndarray | None = None, hi_m: np.ndarray | None = None,
           confidence: np.ndarray | None = None,
           interval: float | None = None) -> WindowErrors:
        y_true_m, y_pred_m = np.asarray(y_true_m, float), np.asarray(y_pred_m, float)
        true_bin, pred_bin = bins.label(y_true_m), bins.label(y_pred_m)
        width_cm = bins.width_m * 100
        n = len(y_true_m)
        covered = (np.full(n, np.nan) if lo_m is None or hi_m is None
                   else ((y_true_m >= lo_m) & (y_true_m <= hi_m)).astype(float))
        conf = np.full(n, np.nan) if confidence is None else np.asarray(confidence, float)
        return cls(hit=(true_bin == pred_bin).astype(float),
                   e_cm=np.abs(true_bin - pred_bin) * width_cm + width_cm / 2,
                   abs_cm=np.abs(y_pred_m - y_true_m) * 100,
                   bin_width_cm=np.full(n, width_cm), covered=covered, confidence=conf,
                   interval=interval)

    def _optional(self, name: str) -> np.ndarray:
        value = getattr(self, name)
        return np.full(len(self.hit), np.nan) if value is None else value

    @classmethod
    def concat(cls, parts: list[WindowErrors]) -> WindowErrors:
        intervals = {p.interval for p in parts if p.interval is not None}
        def joined(name: str) -> np.ndarray:
            return np.concatenate([p._optional(name) for p in parts])

        return cls(joined("hit"), joined("e_cm"), joined("abs_cm"), joined("bin_width_cm"),
                   joined("covered"), joined("confidence"),
                   interval=intervals.pop() if len(intervals) == 1 else None)

    def take(self, index: np.ndarray) -> WindowErrors:
        return WindowErrors(self.hit[index], self.e_cm[index], self.abs_cm[index],
                            self.bin_width_cm[index], self._optional("covered")[index],
                            self._optional("confidence")[index], self.interval)


def summarise_errors(errors: WindowErrors, block: int = DEFAULT_BLOCK,
                     n_boot: int = DEFAULT_BOOT, seed: int = 0) -> Report:
    """Point values and 95 % block-bootstrap intervals of every metric, all from one
    set of resamples (bootstrap_intervals)."""
    n = len(errors.hit)
    covered, conf = errors._optional("covered"), errors._optional("confidence")
    stated = n > 0 and bool(np.isfinite(covered).all())
    calibrated = n > 0 and bool(np.isfinite(conf).all())
    pairs = np.stack([conf, errors.hit], axis=1)

    def abs_stats(v: np.ndarray) -> tuple[float, float, float]:
        return (float(np.mean(v)), *median_and_p90(v))

    def ece_of(v: np.ndarray) -> float:
        return expected_calibration_error(v[:, 0], v[:, 1])

    columns: list[tuple[np.ndarray, Statistic]] = [
        (errors.hit, np.mean), (errors.e_cm, np.mean), (errors.abs_cm, abs_stats)]
    if stated:
        columns.append((covered, np.mean))
    if calibrated:
        columns.append((pairs, ece_of))
    nan = float("nan")
    bounds = iter(bootstrap_intervals(columns, block, n_boot, seed) if n
                  else [(nan, nan)] * 5)

    def interval(value: float) -> Interval:
        lo, hi = next(bounds)
        return Interval(float(value), lo, hi)

    mae, median, p90 = abs_stats(errors.abs_cm) if n else (nan, nan, nan)
    return Report(
        n=n,
        bin_accuracy=interval(np.mean(errors.hit) if n else nan),
        e_cm=interval(np.mean(errors.e_cm) if n else nan),
        mae_cm=interval(mae), median_cm=interval(median), p90_cm=interval(p90),
        bin_width_cm=float(np.mean(errors.bin_width_cm)) if n else nan,
        interval_coverage=interval(np.mean(covered)) if stated else None,
        ece=interval(ece_of(pairs)) if calibrated else None,
        interval=errors.interval if stated else None,
    )


def score(y_true_m: np.ndarray, y_pred_m: np.ndarray, bins: DistanceBins,
          order: np.ndarray | None = None, block: int = DEFAULT_BLOCK,
          n_boot: int = DEFAULT_BOOT, seed: int = 0) -> Report:
    """Score predictions in metres; `order` (e.g. test times) sets the bootstrap's sequence."""
    errors = WindowErrors.of(y_true_m, y_pred_m, bins)
    if order is not None:
        errors = errors.take(np.argsort(order, kind="stable"))
    return summarise_errors(errors, block, n_boot, seed)
