"""Every model and baseline under every protocol, per session: rows, tables and the report.

The command line is `host.evaluate`'s; its --help says how rows are keyed and reused.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from host.core.defaults import WINDOW_TICKS
from host.learning.config import DEFAULT_RECIPE, MODEL_WINDOWS, TrainConfig, default_config
from host.learning.dataset import SessionSeries, fingerprint, make_windows
from host.learning.models import MODELS
from host.learning.preparation import model_series, uses_heading
from host.learning.protocol import run_protocol, summarise
from host.learning.scoring import FoldPrediction, baseline_folds, summarise_folds
from host.learning.splits import PROTOCOLS, make_splits

# Recipes host.evaluate knows besides the bare models: the default one, and the same
# without its reference-level preprocessing (the "with and without" of the references).
RECIPES = (DEFAULT_RECIPE, "default-noref")


def same_interval_groups(series: list[SessionSeries]) -> list[tuple[str, list[SessionSeries]]]:
    """loso groups of the sessions that share a row interval, when that is not all of them:
    a fold that trains on 1.05 s rows and tests on 0.12 s rows is not a lab's case (its
    sessions share one tick), so those folds are also reported apart."""
    by_tick: dict[float, list[SessionSeries]] = {}
    for s in series:
        by_tick.setdefault(round(s.tick_s, 2), []).append(s)
    return [(f"sessions with {tick:g} s rows", group) for tick, group in sorted(by_tick.items())
            if 1 < len(group) < len(series)]


def recipe_config(name: str, series: list[SessionSeries], base: TrainConfig,
                  protocol: str, adapt_s: float, iterations: dict[str, int]) -> TrainConfig:
    """The configuration `name` (a model or a recipe) trains with on `series`."""
    if name in RECIPES:
        tick = float(np.median([s.tick_s for s in series]))
        over = {"reference_settle_s": 0.0, "recipe": name} if name == "default-noref" else {}
        # as host.train: the default recipe with a heading in force reads running means
        heading = name == DEFAULT_RECIPE and uses_heading(series, TrainConfig())
        return default_config(tick, heading, protocol=protocol, adapt_s=adapt_s, seed=base.seed,
                              threads=base.threads, kernel=base.kernel,
                              **over)
    return replace(base, model=name, protocol=protocol, adapt_s=adapt_s,
                   iterations=iterations.get(name, base.iterations),
                   window=MODEL_WINDOWS.get(name, WINDOW_TICKS))

# The paper's Table II (LSTM, its random-split protocol), for the comparison table.
PAPER_TABLE_II = [("Day 1", 93.94, 8.67), ("Day 2", 92.51, 7.36), ("Day 3", 93.89, 8.12),
                  ("Day 4", 92.99, 8.55)]


@dataclass(frozen=True)
class RowKey:
    """What identifies a result row: a rerun skips a row whose key is already there.

    `lr` is None for baselines (their rows carry no "lr"). The constant baseline's row
    for a model row's windows is `key.constant()`."""

    session: str
    protocol: str
    model: str
    iterations: int
    window: int
    adapt_s: float
    seed: int
    fingerprint: str
    lr: float | None = None

    @classmethod
    def of(cls, row: dict[str, Any]) -> RowKey:
        return cls(row["session"], row["protocol"], row["model"], row["iterations"],
                   row["window"], row["adapt_s"], row["seed"], row["fingerprint"],
                   row.get("lr"))

    def fields(self) -> dict[str, Any]:
        """The key as a row's leading fields (no "lr" for a baseline)."""
        out = asdict(self)
        if self.lr is None:
            del out["lr"]
        return out

    def constant(self) -> RowKey:
        """The constant baseline's row on the same windows."""
        return replace(self, model="constant", iterations=0, lr=None)


def baseline_rows(series: list[SessionSeries], protocol: str, window: int, seed: int,
                  adapt_s: float, names: list[str], label: str) -> list[dict[str, Any]]:
    windows = make_windows(series, window)
    splits = make_splits(windows, protocol, seed, adapt_s=adapt_s)
    fp = fingerprint(series)
    rows = []
    for name in names:
        key = RowKey(label, protocol, name, 0, window, adapt_s, seed, fp)
        metrics = summarise_folds(windows, baseline_folds(windows, splits, name), seed)
        rows.append({**key.fields(), "kind": "baseline", "metrics": metrics})
    return rows


def model_key(cfg: TrainConfig, label: str, fp: str) -> RowKey:
    return RowKey(label, cfg.protocol, cfg.name, cfg.iterations, cfg.window, cfg.adapt_s,
                  cfg.seed, fp, cfg.lr)


def model_row(series: list[SessionSeries], cfg: TrainConfig, label: str,
              progress: bool) -> dict[str, Any]:
    windows = make_windows(model_series(series, cfg), cfg.window)
    result = run_protocol(windows, cfg, progress)
    metrics = summarise(result, cfg.seed)
    row = {**model_key(cfg, label, fingerprint(series)).fields(), "kind": "model",
           "batch_size": cfg.batch_size, "metrics": metrics["overall"],
           "sessions": metrics["sessions"], "sessions_constant": metrics["sessions_constant"],
           "folds": metrics["folds"], "calibration": metrics["calibration"]}
    if cfg.recipe:
        row["recipe"] = {"model": cfg.model, "model_kwargs": cfg.model_kwargs,
                         "track": cfg.track, "reference_settle_s": cfg.reference_settle_s,
                         "adapt_method": cfg.adapt_method, "interval": cfg.interval}
    if cfg.track:  # the same folds' arg-max, unfiltered: the tracker's own effect
        raw = [FoldPrediction(f.split, f.raw_pred_m, f.bins) for f in result.folds]
        row["metrics_untracked"] = summarise_folds(windows, raw, cfg.seed)
    return row


def evaluate(all_series: list[SessionSeries], protocols: list[str], models: list[str],
             baselines: list[str], iterations: dict[str, int], base: TrainConfig,
             adapt_s: float, existing: list[dict[str, Any]], save,
             progress: bool = True) -> list[dict[str, Any]]:
    """Rows for every (session group, protocol, model/baseline); `save(rows)` after each."""
    rows = list(existing)
    have = {RowKey.of(r) for r in rows}
    adapts = [float(a) for a in np.atleast_1d(adapt_s)]
    for protocol, adapt in [(p, a) for p in protocols
                            for a in (adapts if p == "loso" else [0.0])]:
        if protocol == "loso":
            groups = [("all sessions", all_series)] if len(all_series) > 1 else []
            groups += same_interval_groups(all_series)
        else:
            groups = [(s.name, [s]) for s in all_series]
        for label, series in groups:
            fp = fingerprint(series)
            configs = {m: recipe_config(m, series, base, protocol, adapt, iterations)
                       for m in models}
            windows_used = sorted({WINDOW_TICKS} | {c.window for c in configs.values()})
            for w in windows_used:
                wanted = baselines if w == WINDOW_TICKS else ["constant"]
                missing = [n for n in wanted
                           if RowKey(label, protocol, n, 0, w, adapt, base.seed, fp) not in have]
                if missing:
                    new = baseline_rows(series, protocol, w, base.seed, adapt, missing, label)
                    rows += new
                    have |= {RowKey.of(r) for r in new}
                    save(rows)
            for model in models:
                cfg = replace(configs[model], adapt_s=adapt)
                if model_key(cfg, label, fp) in have:
                    continue
                rows.append(model_row(series, cfg, label, progress))
                have.add(RowKey.of(rows[-1]))
                save(rows)
    return rows


def _constant_for(rows: list[dict[str, Any]], row: dict[str, Any]) -> dict[str, Any] | None:
    """The constant baseline's metrics on the same windows as `row`, if there is a row."""
    want = RowKey.of(row).constant()
    return next((r["metrics"] for r in rows if RowKey.of(r) == want), None)


def _ci(m: dict[str, Any], digits: int = 1, scale: float = 1.0) -> str:
    return (f"{m['value'] * scale:.{digits}f} "
            f"[{m['lo'] * scale:.{digits}f}, {m['hi'] * scale:.{digits}f}]")


def _stated(m: dict[str, Any]) -> tuple[str, str]:
    """Coverage of the stated interval and ECE, as cells ("-" for baselines)."""
    cov, ece = m.get("interval_coverage"), m.get("ece")
    interval = m.get("interval")
    cov_text = (f"{_ci(cov, 1, 100)} of {interval:.0%}" if cov and interval else "-")
    return cov_text, (_ci(ece, 3) if ece else "-")


def markdown(rows: list[dict[str, Any]]) -> str:
    """One table per protocol; the constant baseline's MAE on the same windows in each row."""
    out = []
    for protocol in PROTOCOLS:
        sel = [r for r in rows if r["protocol"] == protocol]
        if not sel:
            continue
        out.append(f"### Protocol `{protocol}`\n")
        out.append("| session | protocol | model | W | iterations | bin accuracy % | E cm | "
                   "MAE cm [95% CI] | median cm | p90 cm | constant MAE cm (same windows) | "
                   "MAE / constant | interval coverage % | ECE |")
        out.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in sorted(sel, key=lambda r: (r["session"], r["adapt_s"], r["kind"] != "model",
                                            r["model"], r["iterations"])):
            m, c = r["metrics"], _constant_for(rows, r)
            const = _ci(c["mae_cm"]) if c else "n/a"
            ratio = f"{m['mae_cm']['value'] / c['mae_cm']['value']:.2f}" if c else "n/a"
            its = r["iterations"] if r["kind"] == "model" else "-"
            if getattr(MODELS.get(r["model"]), "closed_form", False) or "recipe" in r:
                its = "closed form"
            name = protocol + (f" (adapted on first {r['adapt_s']:g} s)" if r["adapt_s"] else "")
            cov, ece = _stated(m)
            out.append(f"| {r['session']} | {name} | {r['model']} | {r['window']} | {its} | "
                       f"{_ci(m['bin_accuracy'], 1, 100)} | {m['e_cm']['value']:.2f} | "
                       f"{_ci(m['mae_cm'])} | {m['median_cm']['value']:.1f} | "
                       f"{m['p90_cm']['value']:.1f} | {const} | {ratio} | {cov} | {ece} |")
        out.append("")
        per_session = [r for r in sel if r["kind"] == "model" and protocol == "loso"
                       and r.get("sessions_constant")]
        if per_session:
            out.append(f"#### `{protocol}` per held-out session (each fold's training "
                       "sessions named; a fold mixing row intervals is marked)\n")
            out.append("| sessions | held out | model | adapted s | trained on | "
                       "MAE cm [95% CI] | constant MAE cm | MAE / constant | "
                       "interval coverage % | ECE |")
            out.append("|---|---|---|---|---|---|---|---|---|---|")
            for r in sorted(per_session, key=lambda r: (r["session"], r["model"],
                                                        r["adapt_s"])):
                for name, m in sorted(r["sessions"].items()):
                    c = r["sessions_constant"][name]
                    fold: dict[str, Any] = next(
                        (f for f in r["folds"] if name in f["description"]), {})
                    trained = ", ".join(fold.get("train_sessions", [])) or "?"
                    if fold.get("mixed_ticks"):
                        trained += " (MIXED row intervals)"
                    cov, ece = _stated(m)
                    out.append(f"| {r['session']} | {name} | {r['model']} | "
                               f"{r['adapt_s']:g} | {trained} "
                               f"({fold.get('n_train_sessions', '?')}) | {_ci(m['mae_cm'])} | "
                               f"{_ci(c['mae_cm'])} | "
                               f"{m['mae_cm']['value'] / c['mae_cm']['value']:.2f} | "
                               f"{cov} | {ece} |")
            out.append("")
    return "\n".join(out)


def paper_comparison(rows: list[dict[str, Any]], model: str = "lstm") -> str:
    """The paper's Table II beside our LSTM under the same (paper) protocol."""
    ours = sorted((r for r in rows if r["protocol"] == "paper" and r["model"] == model),
                  key=lambda r: (r["session"], r["iterations"]))
    lines = ["| paper dataset | paper acc % | paper E cm | our session | iterations | lr | "
             "our acc % (paper protocol) | our E cm | constant MAE cm |",
             "|---|---|---|---|---|---|---|---|---|"]
    for k in range(max(len(PAPER_TABLE_II), len(ours))):
        day = (f"{PAPER_TABLE_II[k][0]} | {PAPER_TABLE_II[k][1]:.2f} | {PAPER_TABLE_II[k][2]:.2f}"
               if k < len(PAPER_TABLE_II) else " | | ")
        if k >= len(ours):
            lines.append(f"| {day} | (no such session here) | | | | | |")
            continue
        r = ours[k]
        c = _constant_for(rows, r)
        lines.append(f"| {day} | {r['session']} | {r['iterations']} | {r.get('lr', '')} | "
                     f"{100 * r['metrics']['bin_accuracy']['value']:.1f} | "
                     f"{r['metrics']['e_cm']['value']:.2f} | "
                     f"{c['mae_cm']['value'] if c else float('nan'):.1f} |")
    return "\n".join(lines) + "\n"


def curve_table(rows: list[dict[str, Any]], protocol: str = "paper", model: str = "lstm",
                every: int = 250) -> str:
    """Test bin accuracy and E against training iterations (the paper's Fig. 4–5 as a table)."""
    runs = [r for r in rows if r["protocol"] == protocol and r["model"] == model
            and r.get("folds") and r["folds"][0]["curve"]]
    if not runs:
        return f"(no {model} run under protocol `{protocol}`)\n"
    head = " | ".join(f"{r['session']} acc % | {r['session']} E cm" for r in runs)
    lines = [f"| iteration | {head} |", "|---|" + "---|---|" * len(runs)]
    points = sorted({c["iteration"] for r in runs for c in r["folds"][0]["curve"]
                     if c["iteration"] % every == 0 or c["iteration"] == 100})
    for it in points:
        cells = []
        for r in runs:
            c = next((c for c in r["folds"][0]["curve"] if c["iteration"] == it), None)
            cells.append(f"{100 * c['bin_accuracy']:.1f} | {c['e_cm']:.2f}" if c else " | ")
        lines.append(f"| {it} | " + " | ".join(cells) + " |")
    labels = ", ".join(f"{r['session']}: lr {r.get('lr')}, batch {r.get('batch_size')}"
                       for r in runs)
    return "\n".join(lines) + f"\n\n({model}, protocol `{protocol}`; {labels})\n"
