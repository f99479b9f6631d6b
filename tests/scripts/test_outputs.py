"""Scripts write to the git-ignored ``out/`` by default; the tracked docs only with ``--docs``.

Each script exposes ``build_parser()`` and ``output_paths(args)`` (what its ``main`` writes to). The
defaults must lie under ``out/`` and be ignored by git; ``--docs`` must name exactly the tracked files
the docs pages are spliced from. A few cheap real runs with the defaults must leave
``git status --porcelain`` as it was.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = [
    "benchmark",
    "demo",
    "distill",
    "evaluate",
    "feasibility",
    "learned_report",
    "reproduce_paper",
    "robustness",
    "train",
]
#: Minimal argv of a run (benchmark: its full budget is the one that writes tables).
BASE_ARGV: dict[str, list[str]] = {}
#: The flag that writes the tracked files and the repository paths it writes (today's locations).
DOCS: dict[str, tuple[str, set[str]]] = {
    "benchmark": ("--docs", {"docs/results", "docs/results/benchmark.md"}),
    "demo": ("--docs", {"docs/results/demo"}),
    "distill": ("--ship", {"policies/models/distilled_mpc"}),
    "evaluate": ("--docs", {"docs/results/evaluation.json", "docs/results/evaluation.md"}),
    "feasibility": ("--docs", {"docs/results"}),
    "learned_report": (
        "--docs",
        {"docs/results/learned.md", "docs/results/learned.json", "docs/figures/learned_curves.png"},
    ),
    "reproduce_paper": ("--docs", {"docs/results/paper_claims.md", "docs/figures"}),
    "robustness": (
        "--docs",
        {"docs/results", "docs/figures", "docs/results/robustness_cells.jsonl"},
    ),
}


def _script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"_script_{name}", ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _paths(name: str, argv: list[str]) -> dict[str, Path]:
    mod = _script(name)
    args = mod.build_parser().parse_args(BASE_ARGV.get(name, []) + argv)
    return {
        k: (ROOT / p if not Path(p).is_absolute() else Path(p)).resolve()
        for k, p in mod.output_paths(args).items()
    }


def _tracked(path: Path) -> list[str]:
    res = subprocess.run(
        ["git", "ls-files", "--", str(path)], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return res.stdout.split()


def _ignored(path: Path) -> bool:
    res = subprocess.run(["git", "check-ignore", "-q", "--no-index", str(path)], cwd=ROOT)
    return res.returncode == 0


@pytest.mark.parametrize("name", SCRIPTS)
def test_default_outputs_are_under_out_and_ignored(name: str) -> None:
    paths = _paths(name, [])
    assert paths, name
    for key, p in paths.items():
        assert p.is_relative_to(ROOT / "out"), f"{name}: default {key} = {p} is outside out/"
        assert not _tracked(p), f"{name}: default {key} = {p} holds tracked files"
        assert _ignored(p), f"{name}: default {key} = {p} is not git-ignored"


@pytest.mark.parametrize("name", sorted(DOCS))
def test_docs_flag_writes_exactly_the_tracked_docs(name: str) -> None:
    flag, expected = DOCS[name]
    paths = _paths(name, [flag])
    got = {p.relative_to(ROOT).as_posix() for p in paths.values() if p.is_relative_to(ROOT)}
    outside_out = {p for p in got if not p.startswith("out/")}
    assert outside_out == expected, (name, got)
    for rel in expected - {"docs/results/robustness_cells.jsonl"}:  # that one is a git-ignored cache
        assert _tracked(ROOT / rel), f"{name} {flag}: {rel} is not where tracked docs are"


def _status() -> str:
    res = subprocess.run(
        ["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return res.stdout


CHEAP_RUNS = {
    "evaluate": (
        ["--episodes", "1", "--policies", "pd,mpc", "--no-progress"],
        "out/evaluation/evaluation.md",
    ),
    "feasibility": (["--grid", "5", "--samples", "50"], "out/feasibility/feasibility.md"),
    "demo": (["--duration", "1", "--horizon", "2", "--no-plots", "--no-progress"], "out/demo/demo.md"),
}


@pytest.mark.parametrize("name", sorted(CHEAP_RUNS))
def test_running_with_defaults_leaves_the_tree_clean(name: str) -> None:
    argv, product = CHEAP_RUNS[name]
    (ROOT / product).unlink(missing_ok=True)
    before = _status()
    res = subprocess.run(
        [sys.executable, f"scripts/{name}.py", *argv], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert (ROOT / product).is_file(), f"{name} did not write its default {product}"
    assert _status() == before
