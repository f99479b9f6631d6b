"""The import graph points one way: model <- backends/envs/perturbations <- policies <- studies <- scripts.

Every ``import`` and ``from ... import`` statement (module level or inside a function, so a lazy import
cannot hide an upward edge) of every module under ``reachboom_gym/``, ``policies/`` and ``studies/`` is
read with :mod:`ast` and checked against the packages that module may depend on.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: package (path prefix under the repo root) -> top-level names it must never import.
FORBIDDEN: dict[str, set[str]] = {
    "reachboom_gym/model": {
        "gymnasium", "cvxpy", "torch", "stable_baselines3", "policies", "studies", "scripts", "tests"
    },
    "reachboom_gym": {"policies", "studies", "scripts", "tests"},
    "policies": {"studies", "scripts", "tests"},
    "studies": {"scripts", "tests"},
}


def imported_names(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """(line, dotted module name) of every import statement in ``path`` (relative imports resolved
    against its package under ``root``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(root).with_suffix("").parts[:-1])
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                out.append((node.lineno, ".".join([*base, node.module] if node.module else base)))
            else:
                out.append((node.lineno, node.module or ""))
    return out


def _rules(path: Path) -> set[str]:
    rel = path.relative_to(ROOT).as_posix()
    for prefix in sorted(FORBIDDEN, key=len, reverse=True):
        if rel.startswith(prefix + "/"):
            return FORBIDDEN[prefix]
    return set()


def _modules() -> list[Path]:
    return sorted(p for pkg in ("reachboom_gym", "policies", "studies") for p in (ROOT / pkg).rglob("*.py"))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_upward_import(path: Path) -> None:
    forbidden = _rules(path)
    bad = [(line, name) for line, name in imported_names(path) if name.split(".")[0] in forbidden]
    assert not bad, f"{path.relative_to(ROOT)} imports {bad} (forbidden here: {sorted(forbidden)})"


def test_the_walk_sees_lazy_and_relative_imports(tmp_path: Path) -> None:
    """The checker is not vacuous: a function-local import and a relative import are both found."""
    probe = tmp_path / "policies" / "probe.py"
    probe.parent.mkdir()
    probe.write_text("def f():\n    from studies import demo\n    import torch\nfrom . import base\n")
    assert sorted(n for _, n in imported_names(probe, tmp_path)) == ["policies", "studies", "torch"]
    assert "studies" in _rules(ROOT / "policies/x.py")
    assert "torch" in _rules(ROOT / "reachboom_gym/model/x.py")
