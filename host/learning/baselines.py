"""Baselines every learned model is printed next to (numpy only).

Each takes raw-dBm windows (M, W, N) with the target in column 0 and predicts a
distance in metres; `fit` sees training windows only.

- constant: the training mean distance, whatever the input. A model that does not
  beat it has learned nothing usable.
- pathloss: the classic log-distance model RSSI = A − 10·γ·log10(d) fitted on the
  target's window-mean RSSI, inverted, clipped to the training range.
- knn: RSSI fingerprinting: the mean distance of the k training windows whose
  per-node window means are nearest (z-normalised Euclidean distance).
- ridge: ridge regression on window features (mean, std, last, min, max per node).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from host.core.errors import InputError

KNN_CHUNK = 2048  # test windows per distance-matrix chunk (bounds memory)


class Baseline:
    name = "baseline"

    def fit(self, x_dbm: np.ndarray, y_m: np.ndarray) -> Baseline:
        raise NotImplementedError

    def predict(self, x_dbm: np.ndarray) -> np.ndarray:
        raise NotImplementedError


@dataclass
class ConstantMean(Baseline):
    name = "constant"
    value_m: float = float("nan")

    def fit(self, x_dbm: np.ndarray, y_m: np.ndarray) -> ConstantMean:
        self.value_m = float(np.mean(y_m))
        return self

    def predict(self, x_dbm: np.ndarray) -> np.ndarray:
        return np.full(len(x_dbm), self.value_m)


@dataclass
class PathLoss(Baseline):
    """RSSI = a − 10·γ·log10(d); the fit is least squares of RSSI on log10(d)."""

    name = "pathloss"
    a_dbm: float = float("nan")
    gamma: float = float("nan")
    range_m: tuple[float, float] = (0.0, np.inf)

    def fit(self, x_dbm: np.ndarray, y_m: np.ndarray) -> PathLoss:
        rssi = x_dbm[:, :, 0].mean(axis=1)
        slope, self.a_dbm = np.polyfit(np.log10(np.maximum(y_m, 1e-3)), rssi, 1)
        # A non-physical fit (RSSI rising with distance) would invert to nonsense;
        # a tiny positive γ then sends every estimate to a clipped end instead.
        self.gamma = max(-slope / 10.0, 1e-3)
        self.range_m = (float(np.min(y_m)), float(np.max(y_m)))
        return self

    def predict(self, x_dbm: np.ndarray) -> np.ndarray:
        rssi = x_dbm[:, :, 0].mean(axis=1)
        d = 10 ** ((self.a_dbm - rssi) / (10 * self.gamma))
        return np.clip(d, *self.range_m)


def _window_means(x_dbm: np.ndarray) -> np.ndarray:
    return x_dbm.mean(axis=1).astype(np.float64)


@dataclass
class KNNFingerprint(Baseline):
    name = "knn"
    k: int = 15
    _train: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    _y: np.ndarray = field(default_factory=lambda: np.zeros(0))
    _mean: np.ndarray = field(default_factory=lambda: np.zeros(0))
    _std: np.ndarray = field(default_factory=lambda: np.ones(0))

    def fit(self, x_dbm: np.ndarray, y_m: np.ndarray) -> KNNFingerprint:
        f = _window_means(x_dbm)
        self._mean, self._std = f.mean(axis=0), np.maximum(f.std(axis=0), 1e-6)
        self._train, self._y = (f - self._mean) / self._std, np.asarray(y_m, float)
        return self

    def predict(self, x_dbm: np.ndarray) -> np.ndarray:
        q = (_window_means(x_dbm) - self._mean) / self._std
        k = min(self.k, len(self._y))
        out = np.empty(len(q))
        for i in range(0, len(q), KNN_CHUNK):
            d2 = ((q[i:i + KNN_CHUNK, None, :] - self._train[None]) ** 2).sum(axis=2)
            nearest = np.argpartition(d2, k - 1, axis=1)[:, :k]
            out[i:i + KNN_CHUNK] = self._y[nearest].mean(axis=1)
        return out


def window_features(x_dbm: np.ndarray) -> np.ndarray:
    """Mean, std, last, min and max of every node over the window."""
    x = x_dbm.astype(np.float64)
    return np.hstack([x.mean(axis=1), x.std(axis=1), x[:, -1, :], x.min(axis=1), x.max(axis=1)])


@dataclass
class WindowRidge(Baseline):
    name = "ridge"
    penalty: float = 10.0
    _mean: np.ndarray = field(default_factory=lambda: np.zeros(0))
    _std: np.ndarray = field(default_factory=lambda: np.ones(0))
    _w: np.ndarray = field(default_factory=lambda: np.zeros(0))
    _b: float = 0.0

    def fit(self, x_dbm: np.ndarray, y_m: np.ndarray) -> WindowRidge:
        f = window_features(x_dbm)
        self._mean, self._std = f.mean(axis=0), np.maximum(f.std(axis=0), 1e-6)
        z = (f - self._mean) / self._std
        self._b = float(np.mean(y_m))
        gram = z.T @ z + self.penalty * np.eye(z.shape[1])
        self._w = np.linalg.solve(gram, z.T @ (np.asarray(y_m) - self._b))
        return self

    def predict(self, x_dbm: np.ndarray) -> np.ndarray:
        return ((window_features(x_dbm) - self._mean) / self._std) @ self._w + self._b


BASELINES: dict[str, type[Baseline]] = {
    "constant": ConstantMean,
    "pathloss": PathLoss,
    "knn": KNNFingerprint,
    "ridge": WindowRidge,
}


def build_baseline(name: str) -> Baseline:
    try:
        return BASELINES[name]()
    except KeyError:
        raise InputError(f"unknown baseline {name!r} (have: {', '.join(BASELINES)})") from None
