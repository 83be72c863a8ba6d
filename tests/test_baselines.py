"""Baselines: constant mean, log-distance path loss, kNN fingerprint, window ridge."""

from __future__ import annotations

import numpy as np
import pytest

from host.learning.baselines import (
    ConstantMean,
    KNNFingerprint,
    PathLoss,
    WindowRidge,
    build_baseline,
)


def law_windows(n: int = 300, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.8, 3.4, n)
    x = np.empty((n, 20, 5), np.float32)
    x[:, :, 0] = (-40 - 25 * np.log10(d))[:, None]  # γ = 2.5
    x[:, :, 1:] = rng.normal(-60, 1, (n, 20, 4))
    return x, d


def test_constant_predicts_the_training_mean() -> None:
    x, d = law_windows()
    pred = ConstantMean().fit(x, d).predict(x[:5])
    np.testing.assert_allclose(pred, d.mean())


def test_path_loss_recovers_the_exponent_and_inverts() -> None:
    x, d = law_windows()
    model = PathLoss().fit(x, d)
    assert model.gamma == pytest.approx(2.5, rel=1e-4)
    np.testing.assert_allclose(model.predict(x), d, rtol=1e-4)


def test_path_loss_clips_to_the_training_range() -> None:
    x, d = law_windows()
    model = PathLoss().fit(x, d)
    far = x[:1].copy()
    far[:, :, 0] = -120
    assert model.predict(far)[0] == pytest.approx(d.max())


def test_knn_finds_the_matching_fingerprint() -> None:
    x, d = law_windows()
    pred = KNNFingerprint(k=1).fit(x, d).predict(x[:20])
    np.testing.assert_allclose(pred, d[:20])


def test_ridge_fits_a_linear_window_feature() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(-60, 3, (400, 20, 5)).astype(np.float32)
    y = 2 + 0.05 * (x[:, :, 0].mean(axis=1) + 60)
    pred = WindowRidge(penalty=1e-6).fit(x, y).predict(x)
    np.testing.assert_allclose(pred, y, atol=1e-3)
    with pytest.raises(ValueError, match="unknown baseline"):
        build_baseline("oracle")
