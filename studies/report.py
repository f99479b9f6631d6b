"""One renderer for the studies' reports: rows (dicts) in, markdown tables out.

A study computes its tables as data, a list of flat dicts, and says which columns to show; this module
turns them into markdown. Nothing here knows what a study measured:

>>> rows = [{"policy": "mpc", "success_rate": 1.0}, {"policy": "pd", "success_rate": 0.85}]
>>> print("\\n".join(markdown_table(rows, [("policy", "policy"), ("success", "success_rate", ".0%")])))
| policy | success |
|---|---|
| mpc | 100% |
| pd | 85% |
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any

#: A column: (header, key or ``f(row) -> value``) or (header, key or getter, format). The format is a
#: ``format()`` spec (``".0%"``, ``".3f"``, ``"g"``) or ``f(value) -> str``; without one, values are
#: shown with ``str``.
Column = (
    tuple[str, str | Callable[[Mapping[str, Any]], Any]]
    | tuple[str, str | Callable[[Mapping[str, Any]], Any], str | Callable[[Any], str]]
)

#: What a missing value (absent key, None, NaN) shows as.
MISSING = "–"


def cell_text(value: Any, fmt: str | Callable[[Any], str] = "") -> str:
    """One table cell: ``value`` formatted by ``fmt`` (see :data:`Column`), :data:`MISSING` if absent.

    ``|`` is escaped and newlines become spaces, so any text fits in one cell.
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return MISSING
    text = fmt(value) if callable(fmt) else format(value, fmt) if fmt else str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[Column]) -> list[str]:
    """The markdown lines of a table: a header, the separator, one line per row.

    Args:
        rows: the table's rows, dicts.
        columns: what to show (:data:`Column`); a key a row lacks shows :data:`MISSING`.
    """
    head = "| " + " | ".join(c[0] for c in columns) + " |"
    lines = [head, "|" + "---|" * len(columns)]
    for row in rows:
        cells = []
        for col in columns:
            get, fmt = col[1], (col[2] if len(col) > 2 else "")
            value = get(row) if callable(get) else row.get(get)
            cells.append(cell_text(value, fmt))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def pivot(
    rows: Sequence[Mapping[str, Any]],
    index: Sequence[str],
    column: str,
    value: Callable[[Mapping[str, Any]], Any],
) -> tuple[list[dict[str, Any]], list[Hashable]]:
    """A wide table of long rows: one row per distinct ``index`` tuple (first-seen order), one column
    per distinct ``column`` value (first-seen order) holding ``value(row)``.

    Returns:
        (rows with the ``index`` keys and one key per column value, the column values in order).
    """
    out: dict[tuple[Any, ...], dict[str, Any]] = {}
    cols: dict[Hashable, None] = {}
    for r in rows:
        key = tuple(r.get(k) for k in index)
        wide = out.setdefault(key, dict(zip(index, key, strict=True)))
        cols.setdefault(r[column], None)
        wide[str(r[column])] = value(r)
    return list(out.values()), list(cols)
