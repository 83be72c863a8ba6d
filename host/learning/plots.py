"""The run directory's figures: training curves (the paper's Fig. 4–5), error CDF, traces."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")  # files only; no display on a CCU or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

if TYPE_CHECKING:
    from host.learning.results import ProtocolResult


def _save(fig: plt.Figure, path: Path) -> None:
    """Lay out, write at the plots' one resolution, and free the figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _label(result: ProtocolResult) -> str:
    return f"{result.config.model} ({result.config.protocol} protocol)"


def plot_curves(path: Path, result: ProtocolResult) -> None:
    """Test bin accuracy and E against training iterations, one line per fold."""
    fig, (ax_acc, ax_e) = plt.subplots(1, 2, figsize=(10, 4))
    for f in result.folds:
        if not f.curve:
            continue
        it = [c["iteration"] for c in f.curve]
        ax_acc.plot(it, [100 * c["bin_accuracy"] for c in f.curve], label=f"fold {f.split.fold}")
        ax_e.plot(it, [c["e_cm"] for c in f.curve], label=f"fold {f.split.fold}")
    ax_acc.set(xlabel="iteration", ylabel="test bin accuracy (%)", title=_label(result))
    ax_e.set(xlabel="iteration", ylabel="E, average upper bound on error (cm)",
             title=_label(result))
    for ax in (ax_acc, ax_e):
        ax.grid(alpha=0.3)
        if len(result.folds) > 1:
            ax.legend(fontsize=7)
    _save(fig, path)


def plot_error_cdf(path: Path, result: ProtocolResult) -> None:
    ws = result.windows
    idx, pred, _ = result.pooled()
    err = np.sort(np.abs(pred - ws.y_m[idx]) * 100)
    const = np.sort(np.abs(np.concatenate(
        [np.full(len(f.split.test), ws.y_m[f.split.train].mean()) - ws.y_m[f.split.test]
         for f in result.folds])) * 100)
    fig, ax = plt.subplots(figsize=(6, 4))
    for values, name in ((err, _label(result)), (const, "constant training mean")):
        ax.plot(values, np.arange(1, len(values) + 1) / len(values), label=name)
    ax.set(xlabel="absolute error (cm)", ylabel="fraction of test windows",
           title="error CDF")
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path)


def plot_trace(path: Path, result: ProtocolResult) -> None:
    """Predicted and true distance against time for each session's test windows."""
    ws = result.windows
    idx, pred, _ = result.pooled()
    sessions = np.unique(ws.session[idx])
    fig, axes = plt.subplots(len(sessions), 1, figsize=(10, 3 * len(sessions)), squeeze=False)
    for ax, s in zip(axes[:, 0], sessions, strict=True):
        sel = ws.session[idx] == s
        order = np.argsort(ws.t_s[idx[sel]])
        t = ws.t_s[idx[sel]][order]
        ax.plot(t, ws.y_m[idx[sel]][order], ".", ms=2, label="true (median-filtered camera)")
        ax.plot(t, pred[sel][order], ".", ms=2, label="predicted")
        ax.set(xlabel="session time (s)", ylabel="distance to WAP (m)",
               title=f"{ws.names[s]}: {_label(result)}, test windows")
        ax.legend(fontsize=7, markerscale=4)
    _save(fig, path)


def write_plots(run_dir: Path, result: ProtocolResult, metrics: dict[str, Any]) -> None:
    del metrics  # the figures are drawn from the predictions themselves
    plot_curves(run_dir / "curves.png", result)
    plot_error_cdf(run_dir / "error_cdf.png", result)
    plot_trace(run_dir / "trace.png", result)
