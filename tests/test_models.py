"""The paper's models (Table I defaults, overridable) and the context-ridge model."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from host.core.errors import InputError
from host.learning.closed_form import ContextRidge
from host.learning.models import MODELS, build_model, capabilities
from host.learning.networks import CNN, FCN, LSTM


@pytest.mark.parametrize("name", ["fcn", "cnn", "lstm"])
def test_paper_models_map_windows_to_thirty_logits(name: str) -> None:
    torch.manual_seed(0)
    model = build_model(name)
    out = model(torch.randn(7, 20, 5))
    assert out.shape == (7, 30)
    assert torch.isfinite(out).all()


def test_table_one_defaults() -> None:
    fcn = FCN()
    assert [m.out_features for m in fcn.net if isinstance(m, torch.nn.Linear)] == [64, 128, 30]
    cnn = CNN()
    convs = [m.out_channels for m in cnn.features if isinstance(m, torch.nn.Conv2d)]
    assert convs == [8, 16, 32, 32, 64]
    assert any(isinstance(m, torch.nn.Dropout) and m.p == pytest.approx(0.25)
               for m in cnn.features)
    lstm = LSTM()
    assert [r.hidden_size for r in lstm.rnns] == [64, 128]
    heads = [m.out_features for m in lstm.head if isinstance(m, torch.nn.Linear)]
    assert heads == [64, 32, 30]


def test_every_value_is_overridable_from_json_style_kwargs() -> None:
    small = build_model("lstm", cells=[8, 16], hidden=[12], n_bins=10)
    assert [r.hidden_size for r in small.rnns] == [8, 16]
    assert small(torch.zeros(2, 20, 5)).shape == (2, 10)
    wide = build_model("cnn", window=30, n_nodes=7, filters_before_pool=[4], keep_prob=0.5)
    assert wide(torch.zeros(3, 30, 7)).shape == (3, 30)
    with pytest.raises(ValueError, match="unknown model"):
        build_model("transformer")


def test_xavier_initialisation_zero_biases() -> None:
    model = FCN()
    first = model.net[1]
    bound = np.sqrt(6 / (first.in_features + first.out_features))
    assert float(first.weight.detach().abs().max()) <= bound
    assert float(first.bias.detach().abs().max()) == 0.0


def test_context_ridge_recovers_a_linear_law_and_picks_by_inner_cv() -> None:
    rng = np.random.default_rng(0)
    n = 800
    level = np.cumsum(rng.normal(0, 0.3, n + 40))  # slowly wandering target RSSI
    x = np.stack([np.stack([level[i:i + 40], *rng.normal(0, 1, (4, 40))], axis=1)
                  for i in range(n)]).astype(np.float32)
    y = 2.0 + 0.1 * x[:, -10:, 0].mean(axis=1)  # distance follows the 10-tick mean
    centres = np.linspace(y.min(), y.max(), 30)
    model = ContextRidge(window=40, contexts=(1, 10, 40), ridge_grid=(0.01, 1000.0), spreads=())
    model.fit_closed_form(torch.from_numpy(x), y, centres)
    assert model.selected["contexts"] == [10]
    assert model.selected["ridge"] == 0.01
    with torch.no_grad():
        est = model.distance(torch.from_numpy(x)).numpy()
        logits = model(torch.from_numpy(x))
    np.testing.assert_allclose(est, y, atol=1e-3)
    nearest = np.abs(centres[None, :] - y[:, None]).argmin(axis=1)
    assert (logits.argmax(1).numpy() == nearest).mean() > 0.99
    with pytest.raises(ValueError, match="longer than the window"):
        ContextRidge(window=20, contexts=(1, 400))


def test_blend_mixes_its_components_at_the_weight_chosen_and_keeps_it() -> None:
    kw = {"window": 20, "ridge": {"contexts": [1, 20]}, "fingerprint": {"contexts": [20]}}
    x = torch.randn(4, 20, 5)
    for w in (0.0, 0.25, 1.0):
        m = build_model("blend", ridge_weight=w, **kw)
        want = m.mix(torch.softmax(m.ridge(x), 1).detach().numpy(),
                     torch.softmax(m.fingerprint(x), 1).detach().numpy(), w)
        assert np.allclose(torch.exp(m(x)).detach().numpy(), want, atol=1e-6)
    m = build_model("blend", **kw)
    assert m.ridge_weight == 0.5 and m.build_kwargs["ridge_weight"] == 0.5
    m.set_mixing_weight(0.75)
    assert m.build_kwargs["ridge_weight"] == 0.75  # a checkpoint rebuilds the chosen mix
    with pytest.raises(InputError):
        build_model("blend", ridge_weight=1.5, **kw)


def test_every_model_declares_what_it_can_do() -> None:
    # the closed-form models are fitted in one solve; only the blend is a mixture
    assert {n for n in MODELS if capabilities(n).closed_form} == {"ctxridge", "kernelfp", "blend"}
    assert {n for n in MODELS if capabilities(n).mixture} == {"blend"}
    lstm = build_model("lstm")
    assert lstm.components() == ()
    with pytest.raises(NotImplementedError, match="gradient"):
        lstm.fit_closed_form(torch.zeros(2, 20, 5), np.zeros(2), np.zeros(30))
    with pytest.raises(NotImplementedError, match="not a mixture"):
        lstm.set_mixing_weight(0.5)
    blend = build_model("blend", window=20, ridge={"contexts": [1, 20]},
                        fingerprint={"contexts": [20]})
    assert [type(c).__name__ for c in blend.components()] == ["ContextRidge",
                                                             "KernelFingerprint"]
