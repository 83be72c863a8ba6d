"""Our closed-form models: ContextRidge, KernelFingerprint and their Blend (the default
recipe's model; docs/evaluation.md).

They read longer windows than the paper's (running means up to 48 s) and are fitted in
one solve on the training windows, their own settings chosen by blocked
cross-validation inside them.
"""

from __future__ import annotations

import itertools
from typing import Any, ClassVar

import numpy as np
import torch

from host.core.defaults import CONTEXT_WINDOW_TICKS, N_BINS, N_NODES
from host.core.errors import InputError
from host.learning.model_kind import Capabilities, DistanceNet

CLOSED_FORM = Capabilities(closed_form=True)


class ContextRidge(DistanceNet):
    """Honest-best: ridge regression on multi-scale running means, as a bin classifier.

    Features per node: the mean over the last c ticks for each c in `contexts` (c = 1
    is the latest value) and the standard deviation over the last c ticks for each c
    in `spreads`. Which nodes (the target only, or all), which contexts, whether the
    spreads enter the regression, and the ridge penalty, are chosen by blocked cross-validation
    inside the training windows alone (`fit_closed_form`); unchosen features get a
    zero weight, so the module's shape never depends on the data. The regression is
    fitted in closed form. Logits are the log-density of a Gaussian around the
    estimate, −½((estimate − bin centre) / σ)², with σ the error spread seen in the
    inner cross-validation: the arg-max is the nearest bin, a softmax an honest soft
    confidence, and the output contract that of the paper's models. (σ, not the bin
    width, also keeps the logits small enough for float32 parity after export.)
    """

    capabilities: ClassVar[Capabilities] = CLOSED_FORM
    feature_mean: torch.Tensor  # buffers, registered in __init__
    feature_std: torch.Tensor
    weight: torch.Tensor
    bias: torch.Tensor
    centres: torch.Tensor
    sigma_m: torch.Tensor

    def __init__(self, window: int = CONTEXT_WINDOW_TICKS, n_nodes: int = N_NODES,
                 n_bins: int = N_BINS, contexts: tuple[int, ...] = (1, 20, 100, 200, 400),
                 ridge_grid: tuple[float, ...] = (1.0, 100.0, 1000.0, 10000.0),
                 inner_folds: int = 4, top_k: int = 1,
                 spreads: tuple[int, ...] = (), log_distance: bool = False) -> None:
        super().__init__()
        # spreads (e.g. (20, 100)) were tried under blocked CV: 31.5 vs 31.6 cm mean MAE
        # over the three real sessions, so they are off by default.
        if max((*contexts, *spreads)) > window:
            raise InputError(f"context {max((*contexts, *spreads))} ticks is longer than the "
                             f"window {window}")
        self.contexts = tuple(int(c) for c in contexts)
        self.spreads = tuple(int(c) for c in spreads)
        self.n_nodes = n_nodes
        self.ridge_grid = tuple(float(r) for r in ridge_grid)
        self.inner_folds = int(inner_folds)
        self.top_k = max(1, int(top_k))
        # log_distance: regress log(d), the log-distance path-loss law's linear quantity
        # (RSSI = A − 10·γ·log10 d), and return exp of it
        self.log_distance = bool(log_distance)
        n_features = n_nodes * (len(self.contexts) + len(self.spreads))
        self.register_buffer("feature_mean", torch.zeros(n_features))
        self.register_buffer("feature_std", torch.ones(n_features))
        self.register_buffer("weight", torch.zeros(n_features))
        self.register_buffer("bias", torch.zeros(()))
        self.register_buffer("centres", torch.linspace(0.0, 1.0, n_bins))
        self.register_buffer("sigma_m", torch.ones(()))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, (len(contexts) + len(spreads)) * n_nodes), context-major: running means
        of every node, then running standard deviations."""
        means = [x[:, -c:, :].mean(dim=1) for c in self.contexts]
        stds = [x[:, -c:, :].std(dim=1, correction=0) for c in self.spreads]
        return torch.cat(means + stds, dim=1)

    def distance(self, x: torch.Tensor) -> torch.Tensor:
        f = (self.features(x) - self.feature_mean) / self.feature_std
        out = f @ self.weight + self.bias
        return torch.exp(out) if self.log_distance else out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        d = self.distance(x)
        return -0.5 * ((d.unsqueeze(1) - self.centres) / self.sigma_m) ** 2

    def candidate_masks(self) -> list[tuple[str, tuple[int | str, ...], np.ndarray]]:
        """(node set, contexts, feature mask) for every candidate feature set; a
        context list ending in "spread" also uses the running standard deviations."""
        n, k_means = self.n_nodes, len(self.contexts)
        spread_options = [False, True] if self.spreads else [False]
        out = []
        for nodes in ("target", "all"):
            cols = [0] if nodes == "target" else list(range(n))
            for r in range(1, k_means + 1):
                for ctx in itertools.combinations(range(k_means), r):
                    for spread in spread_options:
                        mask = np.zeros((k_means + len(self.spreads)) * n, bool)
                        groups = list(ctx) + (list(range(k_means, k_means + len(self.spreads)))
                                              if spread else [])
                        for g in groups:
                            mask[[g * n + j for j in cols]] = True
                        names = tuple(self.contexts[g] for g in ctx)
                        out.append((nodes, names + (("spread",) if spread else ()), mask))
        return out

    def fit_closed_form(self, x: torch.Tensor, y_m: np.ndarray, centres: np.ndarray,
                        end_tick: np.ndarray | None = None) -> None:
        """Choose features and penalty by inner blocked CV on (x, y_m), then refit on all."""
        with torch.no_grad():
            f = self.features(x).double().numpy()
        y_m = np.asarray(y_m, dtype=np.float64)
        y = np.log(np.maximum(y_m, 1e-3)) if self.log_distance else y_m
        back = np.exp if self.log_distance else (lambda v: v)
        ticks = np.arange(len(y)) if end_tick is None else np.asarray(end_tick)
        folds = _inner_blocked_folds(ticks, self.inner_folds, purge=x.shape[1])
        scored = []
        for nodes, ctx, mask in self.candidate_masks():
            for lam in self.ridge_grid:
                # Too few windows for any inner fold: no score (NaN, said in `selected`),
                # and the stable sort keeps the candidates' order, the simplest first.
                mae = np.mean([np.mean(np.abs(back(_ridge(f[tr][:, mask], y[tr], lam)(
                    f[te][:, mask])) - y_m[te])) for tr, te in folds]) if folds else np.nan
                scored.append((float(mae), nodes, ctx, lam, mask))
        scored.sort(key=lambda c: c[0])
        best = scored[:self.top_k]
        # The average of linear models on the same standardised features is one linear
        # model, so the top-k ensemble costs nothing at inference.
        mean, std = f.mean(axis=0), np.maximum(f.std(axis=0), 1e-6)
        w = np.zeros(f.shape[1])
        for _, _, _, lam, mask in best:
            z = (f[:, mask] - mean[mask]) / std[mask]
            w[mask] += np.linalg.solve(z.T @ z + lam * np.eye(z.shape[1]),
                                       z.T @ (y - y.mean())) / len(best)
        self.selected = {"nodes": best[0][1], "contexts": list(best[0][2]), "ridge": best[0][3],
                         "inner_cv_mae_cm": best[0][0] * 100, "ensemble": len(best)}
        for name, value in (("feature_mean", mean), ("feature_std", std), ("weight", w),
                            ("bias", y.mean()), ("centres", centres),
                            # a Gaussian's sd from its mean absolute error
                            ("sigma_m", max(best[0][0] * np.sqrt(np.pi / 2), 1e-3))):
            getattr(self, name).copy_(torch.as_tensor(np.asarray(value), dtype=torch.float32))


def _ridge(f: np.ndarray, y: np.ndarray, lam: float):
    """Closed-form ridge on standardised features; returns the predictor."""
    mean, std = f.mean(axis=0), np.maximum(f.std(axis=0), 1e-6)
    z = (f - mean) / std
    w = np.linalg.solve(z.T @ z + lam * np.eye(z.shape[1]), z.T @ (y - y.mean()))
    return lambda g: ((g - mean) / std) @ w + y.mean()


def _inner_blocked_folds(ticks: np.ndarray, n_folds: int,
                         purge: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Contiguous folds over the (time-ordered) training windows, purged like `blocked`."""
    folds = []
    for block in np.array_split(np.arange(len(ticks)), n_folds):
        if len(block) == 0:
            continue
        lo, hi = ticks[block].min() - purge + 1, ticks[block].max()
        train = np.flatnonzero((ticks < lo - purge) | (ticks - purge + 1 > hi + purge))
        if len(train) > 1:
            folds.append((train, block))
    return folds


class KernelFingerprint(DistanceNet):
    """RSSI fingerprinting by kernel regression on multi-scale running means.

    Features: each node's mean over the last c ticks for each c in `contexts` (seconds
    scale is set by whoever picks the contexts, see host.learning.config.default_config). A window's
    bin probabilities are the Gaussian-kernel-weighted share of stored training windows
    in each bin (Nadaraya-Watson), mixed with a uniform floor `alpha` so no bin is ever
    ruled out: p = (1 − α)·Σ_i w_i·onehot(bin_i) / Σ_i w_i + α / B, with
    w_i = exp(−|f − f_i|² / 2h²) on standardised features and h² the squared distance
    to the k-th nearest stored window (an adaptive bandwidth: wide where the training
    windows are sparse, narrow where they are dense; the k-th distance is the same
    whichever way ties among neighbours fall, so the exported graph matches).
    Nonlinear where ridge is linear: the same distance can look different from
    different places in the room, and the references' readings depend on where the
    robot's body shadows them.

    Which nodes (target only, or all) and k are chosen by inner blocked
    cross-validation on the training windows (MAE of each window's median), like
    ContextRidge. At most `max_stored` training windows are stored, evenly spread in
    time (consecutive windows are near copies). The stored set's size is a constructor
    argument (`n_stored`, written into build_kwargs after fitting) so a checkpoint
    rebuilds the same shapes.
    """

    capabilities: ClassVar[Capabilities] = CLOSED_FORM
    feature_mean: torch.Tensor  # buffers, registered in __init__
    feature_scale: torch.Tensor
    stored: torch.Tensor
    stored_onehot: torch.Tensor

    def __init__(self, window: int = CONTEXT_WINDOW_TICKS, n_nodes: int = N_NODES,
                 n_bins: int = N_BINS, contexts: tuple[int, ...] = (100, 200, 400),
                 neighbours: tuple[int, ...] = (25, 50, 100, 200, 400),
                 alpha: float = 0.01, max_stored: int = 4000, inner_folds: int = 4,
                 n_stored: int = 1, k: int = 1) -> None:
        super().__init__()
        if max(contexts) > window:
            raise InputError(f"context {max(contexts)} ticks is longer than the window {window}")
        self.contexts = tuple(int(c) for c in contexts)
        self.n_nodes, self.n_bins = n_nodes, n_bins
        self.neighbours = tuple(int(k) for k in neighbours)
        self.alpha = float(alpha)
        self.max_stored = int(max_stored)
        self.inner_folds = int(inner_folds)
        n_features = n_nodes * len(self.contexts)
        self.register_buffer("feature_mean", torch.zeros(n_features))
        self.register_buffer("feature_scale", torch.ones(n_features))  # 0 = unused feature
        self.register_buffer("stored", torch.zeros(int(n_stored), n_features))
        self.register_buffer("stored_onehot", torch.zeros(int(n_stored), n_bins))
        self.k = int(k)  # chosen by fit_closed_form, then kept in build_kwargs

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x[:, -c:, :].mean(dim=1) for c in self.contexts], dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = (self.features(x) - self.feature_mean) * self.feature_scale
        d2 = ((f * f).sum(1, keepdim=True) + (self.stored * self.stored).sum(1)
              - 2.0 * f @ self.stored.T).clamp_min(0.0)
        k = min(self.k, self.stored.shape[0])
        h2 = torch.topk(d2, k, dim=1, largest=False).values[:, -1:].clamp_min(1e-6)
        score = -d2 / (2.0 * h2)
        w = torch.exp(score - score.max(dim=1, keepdim=True).values)
        share = (w @ self.stored_onehot) / w.sum(dim=1, keepdim=True)
        return torch.log((1.0 - self.alpha) * share + self.alpha / self.n_bins)

    def _masks(self) -> list[tuple[str, np.ndarray]]:
        n, k = self.n_nodes, len(self.contexts)
        target = np.zeros(n * k, bool)
        target[np.arange(k) * n] = True
        return [("target", target), ("all", np.ones(n * k, bool))]

    @staticmethod
    def _shares(f_query: np.ndarray, f_stored: np.ndarray, onehot: np.ndarray,
                ks: tuple[int, ...]) -> list[np.ndarray]:
        """For each k: (M, B) kernel shares of the stored windows' bins."""
        out: list[list[np.ndarray]] = [[] for _ in ks]
        for i in range(0, len(f_query), 1024):
            q = f_query[i:i + 1024]
            d2 = np.maximum((q * q).sum(1)[:, None] + (f_stored * f_stored).sum(1)[None]
                            - 2.0 * q @ f_stored.T, 0.0)
            part = np.sort(d2, axis=1)
            for j, k in enumerate(ks):
                h2 = np.maximum(part[:, min(k, d2.shape[1]) - 1:min(k, d2.shape[1])], 1e-6)
                s = -d2 / (2 * h2)
                w = np.exp(s - s.max(axis=1, keepdims=True))
                out[j].append((w @ onehot) / w.sum(axis=1, keepdims=True))
        return [np.concatenate(o) if o else np.zeros((0, onehot.shape[1])) for o in out]

    def fit_closed_form(self, x: torch.Tensor, y_m: np.ndarray, centres: np.ndarray,
                        end_tick: np.ndarray | None = None) -> None:
        with torch.no_grad():
            f = self.features(x).double().numpy()
        y = np.asarray(y_m, dtype=np.float64)
        centres = np.asarray(centres, dtype=np.float64)
        width = centres[1] - centres[0] if len(centres) > 1 else 1.0
        labels = np.clip(np.round((y - centres[0]) / width).astype(np.int64), 0,
                         len(centres) - 1)
        onehot = np.eye(len(centres))[labels]
        mean, std = f.mean(axis=0), np.maximum(f.std(axis=0), 1e-6)
        z = (f - mean) / std
        ticks = np.arange(len(y)) if end_tick is None else np.asarray(end_tick)
        folds = _inner_blocked_folds(ticks, self.inner_folds, purge=x.shape[1])
        scored = []
        for nodes, mask in self._masks():
            zm = z * mask
            maes = np.zeros(len(self.neighbours))
            for tr, te in folds:
                keep = _spread(tr, self.max_stored)
                shares = self._shares(zm[te], zm[keep], onehot[keep], self.neighbours)
                maes += [np.mean(np.abs(_median_of(sh, centres, width) - y[te])) / len(folds)
                         for sh in shares]
            scored += [(float(m), nodes, k, mask) for m, k in zip(maes, self.neighbours,
                                                                   strict=True)]
        scored.sort(key=lambda c: c[0])
        mae, nodes, k, mask = scored[0]
        keep = _spread(np.arange(len(y)), self.max_stored)
        scale = mask / std
        self.k = int(k)
        self.selected = {"nodes": nodes, "k": int(k), "inner_cv_mae_cm": mae * 100,
                         "stored": len(keep)}
        self.stored = torch.as_tensor((f[keep] - mean) * scale, dtype=torch.float32)
        self.stored_onehot = torch.as_tensor(onehot[keep], dtype=torch.float32)
        for name, value in (("feature_mean", mean), ("feature_scale", scale)):
            getattr(self, name).copy_(torch.as_tensor(np.asarray(value), dtype=torch.float32))
        self.build_kwargs.update(n_stored=len(keep), k=int(k))


class Blend(DistanceNet):
    """A mixture of two model families' bin probabilities: ContextRidge (linear in the
    running means, extrapolates) and KernelFingerprint (nonlinear, bounded by what it
    has seen): p = w·softmax(ridge) + (1 − w)·softmax(kfp). Neither is tuned to the
    other; w (`ridge_weight`, ½ until chosen) is chosen with the tracker's calibration on
    held-out folds (fold_calibration.calibrate, calibration.choose_tracking) and kept in
    build_kwargs. `ridge` and `fingerprint` are the two models' keyword arguments."""

    capabilities: ClassVar[Capabilities] = Capabilities(closed_form=True, mixture=True)

    def __init__(self, window: int = CONTEXT_WINDOW_TICKS, n_nodes: int = N_NODES,
                 n_bins: int = N_BINS, ridge: dict[str, Any] | None = None,
                 fingerprint: dict[str, Any] | None = None,
                 ridge_weight: float = 0.5) -> None:
        super().__init__()
        if not 0.0 <= float(ridge_weight) <= 1.0:
            raise InputError(f"ridge_weight {ridge_weight} is not between 0 and 1")
        self.ridge_weight = float(ridge_weight)
        def kw(d: dict[str, Any] | None) -> dict[str, Any]:
            return {k: tuple(v) if isinstance(v, list) else v for k, v in (d or {}).items()}
        self.ridge = ContextRidge(window, n_nodes, n_bins, **kw(ridge))
        self.fingerprint = KernelFingerprint(window, n_nodes, n_bins, **kw(fingerprint))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        p = self.mix(torch.softmax(self.ridge(x), dim=1),
                     torch.softmax(self.fingerprint(x), dim=1), self.ridge_weight)
        # at w = 1 nothing floors the ridge's far tail: a bin it rules out in float32
        # keeps a finite logit (the fingerprint's own floor does that below w = 1)
        return torch.log(p.clamp_min(1e-30))

    def components(self) -> tuple[DistanceNet, ...]:
        """The two mixed models, in the order of `mix`'s weight."""
        return self.ridge, self.fingerprint

    def mix(self, first_p: Any, second_p: Any, weight: float) -> Any:
        """The blend's probabilities from its components' (numpy arrays or tensors) at
        ridge weight `weight`."""
        return weight * first_p + (1.0 - weight) * second_p

    def set_mixing_weight(self, weight: float) -> None:
        self.ridge_weight = float(weight)
        self.build_kwargs["ridge_weight"] = float(weight)

    def fit_closed_form(self, x: torch.Tensor, y_m: np.ndarray, centres: np.ndarray,
                        end_tick: np.ndarray | None = None) -> None:
        self.ridge.fit_closed_form(x, y_m, centres, end_tick)
        self.fingerprint.build_kwargs = {}
        self.fingerprint.fit_closed_form(x, y_m, centres, end_tick)
        self.selected = {"ridge": self.ridge.selected, "fingerprint": self.fingerprint.selected}
        fp = dict(self.build_kwargs.get("fingerprint") or {})
        fp.update(self.fingerprint.build_kwargs)
        self.build_kwargs["fingerprint"] = fp


def _spread(index: np.ndarray, at_most: int) -> np.ndarray:
    """At most `at_most` of `index`, evenly spread."""
    if len(index) <= at_most:
        return index
    return index[np.linspace(0, len(index) - 1, at_most).astype(np.int64)]


def _median_of(share: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """Median of per-bin distributions, linear within the bin."""
    cdf = np.cumsum(share, axis=1)
    j = np.clip((cdf < 0.5).sum(axis=1), 0, share.shape[1] - 1)
    rows = np.arange(len(share))
    before = np.where(j > 0, cdf[rows, np.maximum(j - 1, 0)], 0.0)
    frac = (0.5 - before) / np.maximum(share[rows, j], 1e-12)
    return centres[j] - width / 2 + np.clip(frac, 0, 1) * width
