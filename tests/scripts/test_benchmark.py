"""scripts/benchmark.py runs every suite on the small budget and writes JSON and markdown."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from studies.benchmarks import results_markdown

ROOT = Path(__file__).resolve().parents[2]


def test_benchmark_smoke(tmp_path: Path) -> None:
    out, md = tmp_path / "b.json", tmp_path / "b.md"
    res = subprocess.run(
        [
            sys.executable,
            "scripts/benchmark.py",
            "--budget",
            "small",
            "--suites",
            "model",
            "--out",
            str(out),
            "--md",
            str(md),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    names = [r["name"] for r in data["rows"]]
    assert any("linearize lagrangian" in n for n in names)
    assert all(isinstance(r["value"], float) and r["value"] > 0 for r in data["rows"])
    assert "| model |" in md.read_text()


def test_benchmark_rejects_unknown_suite() -> None:
    res = subprocess.run(
        [sys.executable, "scripts/benchmark.py", "--suites", "nope"], cwd=ROOT, capture_output=True, text=True
    )
    assert res.returncode != 0 and "nope" in res.stderr


def _script() -> object:
    import importlib.util

    spec = importlib.util.spec_from_file_location("benchmark_script", ROOT / "scripts" / "benchmark.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_merge_results_replaces_only_the_suites_run(tmp_path: Path) -> None:
    """Re-measuring one suite keeps the stored rows of the others (and drops suites that no longer exist)."""
    mod = _script()
    store = tmp_path / "benchmark.json"
    first = [
        {"suite": "model", "name": "a", "value": 1.0, "unit": "ms", "target": "", "ok": None},
        {"suite": "env", "name": "b", "value": 2.0, "unit": "ms", "target": "", "ok": None},
        {"suite": "gone", "name": "c", "value": 3.0, "unit": "ms", "target": "", "ok": None},
    ]
    facts = {"model": {"when": "t0", "load": 1.0}, "env": {"when": "t0", "load": 1.0}}
    mod.merge_results(store, first, facts)  # type: ignore[attr-defined]
    new = [{"suite": "env", "name": "b2", "value": 5.0, "unit": "ms", "target": "", "ok": True}]
    rows, out = mod.merge_results(store, new, {"env": {"when": "t1", "load": 2.5}})  # type: ignore[attr-defined]
    assert [(r["suite"], r["name"]) for r in rows] == [("env", "b2"), ("model", "a")]
    assert out == {"model": {"when": "t0", "load": 1.0}, "env": {"when": "t1", "load": 2.5}}
    meta = {"budget": "full", "python": "3", "machine": "x", "cores": 2, "suites": out}
    md = results_markdown(rows, meta)
    assert "env t1 (load 2.5)" in md and "| env | b2 | 5 | ms |  | yes |" in md
