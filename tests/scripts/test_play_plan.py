"""scripts/play_plan.py plans the rock grasp with SCP and plays it open loop on the emulator."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from reachboom_gym.backends.dynamixel.runner import read_log, read_plan_csv

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.hardware
def test_play_plan_smoke(tmp_path: Path) -> None:
    res = subprocess.run(
        [
            sys.executable,
            "scripts/play_plan.py",
            "--emulate",
            "--horizon",
            "3",
            "--extra-steps",
            "2",
            "--out",
            str(tmp_path),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=180,
        env={"MPLBACKEND": "Agg", **__import__("os").environ},
    )
    assert res.returncode == 0, res.stderr
    # 3 s is too short for the rock grasp within the deployer's 0.17 m/s: the plan says so, and plays
    assert "goal_not_reached" in res.stdout
    plan = read_plan_csv(tmp_path / "rock_grasp_plan.csv")
    assert plan["t"].size == 31 and plan["q_2"][0] == pytest.approx(0.15, abs=1e-6)
    log = read_log(tmp_path / "play_plan.csv")
    assert log["t"].size == 32 * 2  # 32 steps x 2 cycles of the prototype's 20 Hz loop
    # the boom follows the plan's direction (it extends)
    assert log["q_2"][-1] > 0.25
    assert (tmp_path / "play_plan.png").stat().st_size > 10_000
