"""The one report renderer: rows in, markdown tables out."""

from __future__ import annotations

import math

from studies.report import MISSING, cell_text, markdown_table, pivot


def test_markdown_table_formats_each_column_and_marks_missing_values() -> None:
    rows = [{"a": "x", "v": 0.125, "n": 3}, {"a": "y|z", "v": math.nan}]
    lines = markdown_table(
        rows, [("name", "a"), ("value", "v", ".1%"), ("twice", lambda r: r.get("n", 0) * 2)]
    )
    assert lines == [
        "| name | value | twice |",
        "|---|---|---|",
        "| x | 12.5% | 6 |",
        f"| y\\|z | {MISSING} | 0 |",
    ]
    assert cell_text(None) == MISSING and cell_text(2.5, lambda v: f"<{v}>") == "<2.5>"
    assert cell_text("a\nb") == "a b"


def test_pivot_spreads_long_rows_into_columns_in_first_seen_order() -> None:
    rows = [
        {"cell": "nominal", "policy": "mpc", "s": 1.0},
        {"cell": "nominal", "policy": "pd", "s": 0.5},
        {"cell": "delay", "policy": "pd", "s": 0.25},
    ]
    wide, cols = pivot(rows, ["cell"], "policy", lambda r: r["s"])
    assert cols == ["mpc", "pd"]
    assert wide == [{"cell": "nominal", "mpc": 1.0, "pd": 0.5}, {"cell": "delay", "pd": 0.25}]
    table = markdown_table(wide, [("cell", "cell"), *((c, c, ".0%") for c in cols)])
    assert table[-1] == f"| delay | {MISSING} | 25% |"
