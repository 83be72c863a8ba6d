"""The heading evaluation's tables: its scores (host.evaluate.heading) as Markdown.

`heading_markdown` gives one row per simulated session and a pooled row, each
variant's MAE beside the constant's and its interval's coverage, and the pattern's
settling; `recordings_markdown` the direction-aware filter beside the plain one on
recorded sessions; `boards_markdown` the fused boards' heading term. Apart from the
scoring so that what is measured and how it is shown change separately.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from host.evaluate.heading import VARIANTS, BoardsStudy, SessionReport, VariantScore


def recordings_markdown(results: Sequence[tuple[str, dict[str, VariantScore]]]) -> str:
    lines = ["| session | rows | constant MAE cm | plain MAE cm (× constant, coverage %) | "
             "direction-aware MAE cm (× constant, coverage %) | learned half-offset dB |",
             "|" + "---|" * 6]
    for name, scores in results:
        p, d = scores["plain"], scores["direction"]
        lines.append(f"| {name} | {len(p.abs_err_m)} | {p.constant_mae_cm:.1f} | "
                     f"{p.mae_cm:.1f} ({p.mae_cm / p.constant_mae_cm:.2f}, "
                     f"{100 * p.covered.mean():.0f}) | {d.mae_cm:.1f} "
                     f"({d.mae_cm / d.constant_mae_cm:.2f}, {100 * d.covered.mean():.0f}) | "
                     f"{d.extra['delta_db']:+.2f} |")
    return "\n".join(lines)


def _pooled(reports: Sequence[SessionReport], variant: str) -> VariantScore:
    parts = [r.scores[variant] for r in reports]
    return VariantScore(np.concatenate([p.abs_err_m for p in parts]),
                        np.concatenate([p.constant_abs_err_m for p in parts]),
                        np.concatenate([p.covered for p in parts]))


def heading_markdown(reports: Sequence[SessionReport], variants: Sequence[str] = VARIANTS
                     ) -> str:
    """One row per session and a pooled row: each variant's MAE cm (× the constant), the
    constant's, the 80 % interval coverage, and the pattern's settling."""
    head = ["session", "rows", "constant MAE cm"]
    head += [f"{v} MAE cm (× constant, coverage %)" for v in variants]
    head += ["heading term std dB", "true p-p dB", "label-free p-p dB at 5 min / end",
             "settled s after the first turn"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def cells(scores: dict[str, VariantScore]) -> list[str]:
        first = next(iter(scores.values()))
        out = [str(len(first.abs_err_m)), f"{first.constant_mae_cm:.1f}"]
        for v in variants:
            s = scores[v]
            out.append(f"{s.mae_cm:.1f} ({s.mae_cm / s.constant_mae_cm:.2f}, "
                       f"{100 * s.covered.mean():.0f})")
        return out

    for r in reports:
        settle = "never" if not np.isfinite(r.settle_s) else f"{r.settle_s:.0f}"
        lines.append("| " + " | ".join([r.name, *cells(r.scores), f"{r.heading_term_std_db:.1f}",
                                        f"{r.true_p2p_db:.1f}",
                                        f"{r.fitted_p2p_5min_db:.1f} / {r.fitted_p2p_db:.1f}",
                                        settle]) + " |")
    pooled = {v: _pooled(reports, v) for v in variants}
    lines.append("| " + " | ".join(["**pooled**", *cells(pooled), "", "", "", ""]) + " |")
    lines.append("")
    for v in variants:
        if v == "plain":
            continue
        below_const = sum(r.scores[v].mae_cm < r.scores[v].constant_mae_cm for r in reports)
        below_plain = sum(r.scores[v].mae_cm < r.scores["plain"].mae_cm for r in reports)
        lines.append(f"- {v}: pooled {pooled[v].mae_cm / pooled[v].constant_mae_cm:.2f} × the "
                     f"constant, {pooled[v].mae_cm / pooled['plain'].mae_cm:.3f} × plain; "
                     f"below the constant on {below_const} of {len(reports)} sessions, below "
                     f"plain on {below_plain}.")
    return "\n".join(lines)


def boards_markdown(rows: Sequence[BoardsStudy]) -> str:
    lines = ["| boards on the robot | heading term std dB | peak to peak dB (1st-99th "
             "percentile) | std against one board |", "|---|---|---|---|"]
    for b in rows:
        lines.append(f"| {b.boards} | {b.std_db:.2f} | {b.p2p_db:.1f} | {b.ratio:.2f} |")
    return "\n".join(lines)
