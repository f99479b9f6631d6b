"""scripts/demo.py runs the main job on a short window and writes the table, JSON and three PNGs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import demo  # noqa: E402


def test_demo_smoke(tmp_path: Path, capsys: object) -> None:
    assert demo.main(["--duration", "3", "--horizon", "4", "--out-dir", str(tmp_path), "--no-progress"]) == 0
    out = capsys.readouterr().out  # type: ignore[attr-defined]
    # a 4 s horizon is too short for the paper task within the speed limits: the plan says so
    assert "SCP plan: goal_not_reached" in out and "SCP-MPC" in out and "PD" in out
    for name in ("demo_paths_3d.png", "demo_joints.png", "demo_efforts.png"):
        f = tmp_path / name
        assert f.stat().st_size > 10_000 and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((tmp_path / "demo.json").read_text())
    assert set(data["metrics"]) == {"SCP (open loop)", "SCP-MPC", "PD (Kp = Kv = 5, unsaturated)"}
    assert all(m["steps"] == 30 for m in data["metrics"].values())  # the whole 3 s window
    assert data["metrics"]["PD (Kp = Kv = 5, unsaturated)"]["limit_violation_steps"] > 0
    assert data["metrics"]["SCP-MPC"]["limit_violation_steps"] == 0
