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


def block_bootstrap(values: np.ndarray, stat, block: int = DEFAULT_BLOCK,
                    n_boot: int = DEFAULT_BOOT, seed: int = 0) -> tuple[float, float]:
    """95 % interval of stat(values) from a moving-block bootstrap over the sequence."""
    values = np.asarray(values)
    n = len(values)
    if n == 0:
        return float("nan"), float("nan")
    block = max(1, min(block, n))
    n_blocks = int(np.ceil(n / block))
    rng = np.random.default_rng(seed)
    starts = rng.integers(0, n - block + 1, size=(n_boot, n_blocks))
    idx = (starts[:, :, None] + np.arange(block)).reshape(n_boot, -1)[:, :n]
    stats = np.array([stat(values[i]) for i in idx])
    return float(np.percentile(stats, 2.5)), float(np.percentile(stats, 97.5))


def _interval(values: np.ndarray, stat, scale: float, block: int, n_boot: int,
              seed: int) -> Interval:
    lo, hi = block_bootstrap(values, stat, block, n_boot, seed)
    return Interval(float(stat(values)) * scale, lo * scale, hi * scale)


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
    """Point values and 95 % block-bootstrap intervals of every metric."""
    args = (block, n_boot, seed)
    covered, conf = errors._optional("covered"), errors._optional("confidence")
    stated = len(covered) > 0 and bool(np.isfinite(covered).all())
    calibrated = len(conf) > 0 and bool(np.isfinite(conf).all())
    pairs = np.stack([conf, errors.hit], axis=1)
    return Report(
        n=len(errors.hit),
        bin_accuracy=_interval(errors.hit, np.mean, 1.0, *args),
        e_cm=_interval(errors.e_cm, np.mean, 1.0, *args),
        mae_cm=_interval(errors.abs_cm, np.mean, 1.0, *args),
        median_cm=_interval(errors.abs_cm, np.median, 1.0, *args),
        p90_cm=_interval(errors.abs_cm, lambda v: np.percentile(v, 90), 1.0, *args),
        bin_width_cm=float(np.mean(errors.bin_width_cm)) if len(errors.hit) else float("nan"),
        interval_coverage=_interval(covered, np.mean, 1.0, *args) if stated else None,
        ece=(_interval(pairs, lambda v: expected_calibration_error(v[:, 0], v[:, 1]), 1.0,
                       *args) if calibrated else None),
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
