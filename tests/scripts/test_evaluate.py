"""scripts/evaluate.py runs policies over a seeded suite and writes JSON + markdown."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import evaluate  # noqa: E402


def test_evaluate_smoke(tmp_path: Path) -> None:
    out, md = tmp_path / "e.json", tmp_path / "e.md"
    res = subprocess.run(
        [sys.executable, "scripts/evaluate.py", "--episodes", "2", "--policies", "pd,mpc",
         "--out", str(out), "--md", str(md), "--no-progress"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    assert set(data["metrics"]) == {"pd", "mpc"}
    assert data["metrics"]["mpc"]["episodes"] == 2 and len(data["episodes"]) == 4
    assert "| mpc |" in md.read_text() and "| mpc |" in res.stdout


def test_evaluate_rejects_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        evaluate.main(["--policies", "lqr", "--out", str(tmp_path / "x.json")])
    with pytest.raises(SystemExit):
        evaluate.main(["--env-kwargs", "[1, 2]", "--out", str(tmp_path / "x.json")])
    with pytest.raises(SystemExit):
        evaluate.main(["--episodes", "0", "--out", str(tmp_path / "x.json")])


def test_evaluate_goal_env(tmp_path: Path) -> None:
    """The issue's command on the goal env (Dict observations): runs and reports."""
    out, md = tmp_path / "g.json", tmp_path / "g.md"
    res = subprocess.run(
        [sys.executable, "scripts/evaluate.py", "--env", "ReachBoomGoal-v0", "--policies", "pd",
         "--episodes", "2", "--out", str(out), "--md", str(md), "--no-progress"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    assert data["env"] == "ReachBoomGoal-v0" and data["metrics"]["pd"]["episodes"] == 2
    assert "| pd |" in md.read_text()
