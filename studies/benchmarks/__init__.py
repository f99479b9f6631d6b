"""Benchmark suites run by ``scripts/benchmark.py``.

Each module in this package defines ``run(budget: str) -> list[dict]``; every dict is one row with
keys ``suite``, ``name``, ``value``, ``unit``, ``target`` (a string such as ``"<= 2 ms"`` or ``""``)
and ``ok`` (bool or None), plus any extra facts. ``budget`` is ``"small"`` (CI smoke) or ``"full"``.
Suites measure ratios side by side in one run; none of them lives in the unit tests.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from studies.report import Column, markdown_table

Row = dict[str, Any]

#: The columns of the benchmark table (``results_markdown``).
ROW_COLUMNS: list[Column] = [
    ("suite", "suite"), ("benchmark", "name"), ("value", "value", ".4g"), ("unit", "unit"),
    ("target", "target"), ("ok", "ok", lambda ok: "yes" if ok else "**no**"),
]  # fmt: skip


def suite_names() -> list[str]:
    """Names of the benchmark modules in this package, sorted."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def load_suite(name: str) -> Callable[[str], list[Row]]:
    """The ``run`` function of the suite module ``name``."""
    fn: Callable[[str], list[Row]] = importlib.import_module(f"{__name__}.{name}").run
    return fn


def rerender(name: str, folder: Path) -> bool:
    """Rewrite suite ``name``'s page in ``folder`` from its stored JSON there (nothing re-run); False if
    the suite writes no page of its own."""
    module = importlib.import_module(f"{__name__}.{name}")
    if not hasattr(module, "rerender"):
        return False
    module.rerender(folder)
    return True


def time_call(fn: Callable[[], object], repeat: int, warmup: int = 3) -> list[float]:
    """Wall times (s) of ``repeat`` calls of ``fn`` after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def load_avg() -> float:
    """1-minute load average of this (shared) machine, rounded to 0.01, for a speed row's facts (NaN
    where the OS has none)."""
    return round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else float("nan")


def median(xs: list[float]) -> float:
    """Median of a list of floats."""
    return float(statistics.median(xs))


def percentile(xs: list[float], q: float) -> float:
    """The q-th percentile (0..100) of a list of floats (nearest rank)."""
    s = sorted(xs)
    k = min(len(s) - 1, max(0, int(round(q / 100.0 * (len(s) - 1)))))
    return float(s[k])


def row(
    suite: str, name: str, value: float, unit: str, target: str = "", ok: bool | None = None, **extra: Any
) -> Row:
    """One benchmark row (see the module docstring)."""
    return {"suite": suite, "name": name, "value": value, "unit": unit, "target": target, "ok": ok, **extra}


def results_markdown(rows: list[Row], meta: dict[str, Any]) -> str:
    """The benchmark rows as a markdown page (``benchmark.md``, spliced into the docs).

    ``meta``: ``budget``, ``python``, ``machine``, ``cores`` and optionally ``suites``: suite ->
    {"when": ISO time, "load": 1-min load average at its start}.
    """
    lines = [
        f"Measured by `python scripts/benchmark.py` (budget {meta['budget']}, Python {meta['python']}, "
        f"{meta['machine']}, {meta['cores']} cores).",
        "",
    ]
    suites = meta.get("suites") or {}
    if suites:
        when = ", ".join(f"{name} {s['when']} (load {s['load']:.1f})" for name, s in sorted(suites.items()))
        lines += [f"When each suite ran (UTC) and the 1-minute load average as it started: {when}.", ""]
    return "\n".join(lines + markdown_table(rows, ROW_COLUMNS)) + "\n"
