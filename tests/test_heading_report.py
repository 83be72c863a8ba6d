"""The heading evaluation's tables: the pooled row weighs every row alike, each variant
stands beside the constant of the same rows, and 'never' is said for a pattern that
did not settle."""

from __future__ import annotations

import numpy as np

from host.evaluate.heading import BoardsStudy, SessionReport, VariantScore
from host.evaluate.heading_report import boards_markdown, heading_markdown


def _score(errors_m: list[float], constant_m: list[float], covered: list[bool]
           ) -> VariantScore:
    return VariantScore(np.array(errors_m), np.array(constant_m), np.array(covered))


def _report(name: str, plain: VariantScore, heading: VariantScore, settle_s: float
            ) -> SessionReport:
    return SessionReport(name, {"plain": plain, "heading": heading}, true_p2p_db=10.0,
                         fitted_p2p_db=9.0, fitted_p2p_5min_db=6.5, first_turn_s=12.0,
                         settle_s=settle_s, heading_term_std_db=3.5)


def test_the_table_pools_rows_and_names_the_constant_beside_each_variant() -> None:
    a = _report("a", _score([0.4, 0.4], [0.5, 0.5], [True, False]),
                _score([0.2, 0.2], [0.5, 0.5], [True, True]), settle_s=250.0)
    b = _report("b", _score([0.6, 0.6, 0.6, 0.6], [0.5] * 4, [True] * 4),
                _score([0.4] * 4, [0.5] * 4, [False] * 4), settle_s=float("nan"))
    text = heading_markdown([a, b], variants=("plain", "heading"))
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines()
            if line.startswith("| ")}
    assert "| 2 | 50.0 | 40.0 (0.80, 50) | 20.0 (0.40, 100) | 3.5 | 10.0 | 6.5 / 9.0 | 250 |" \
        in rows["a"]
    assert rows["b"].endswith("| never |")
    # pooled over the 6 rows: plain (0.8 + 2.4) / 6 = 53.3 cm, heading (0.4 + 1.6) / 6
    assert "| 6 | 50.0 | 53.3 (1.07, 83) | 33.3 (0.67, 33) |" in rows["**pooled**"]
    assert ("- heading: pooled 0.67 × the constant, 0.625 × plain; below the constant on "
            "2 of 2 sessions, below plain on 2.") in text


def test_the_boards_table_has_a_row_per_board_count() -> None:
    text = boards_markdown([BoardsStudy(1, 3.6, 12.0, 1.0), BoardsStudy(2, 2.3, 8.1, 0.64)])
    assert text.splitlines()[-1] == "| 2 | 2.30 | 8.1 | 0.64 |"
    assert len(text.splitlines()) == 4
