"""scripts/learned_report.py evaluates shipped models through the harness and writes md, JSON and PNGs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_learned_report_smoke(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "scripts"))
    import learned_report

    argv = ["--goals", "2", "--models", "distilled_mpc", "sac", "--baselines", "pd_saturated"]
    assert learned_report.main([*argv, "--out-dir", str(tmp_path), "--no-progress"]) == 0
    md = (tmp_path / "learned.md").read_text()
    assert "| distilled_mpc |" in md and "| pd_saturated |" in md and "## Training" in md
    data = json.loads((tmp_path / "learned.json").read_text())
    # The RL model runs as trained and behind the speed shield; the student has its shield built in.
    assert set(data["metrics"]) == {"pd_saturated", "distilled_mpc", "sac", "sac+shield"}
    assert data["metrics"]["sac+shield"]["constraint_violation_steps"] <= data["metrics"]["sac"][
        "constraint_violation_steps"
    ]
    assert len(data["episodes"]) == 8 and data["suite"]["goals"] == 2
    rows = (tmp_path / "learned_seed_curves.csv").read_text().splitlines()
    assert rows[0] == "model,x_kind,x,mean,ci95_lo,ci95_hi,seeds" and any(r.startswith("sac,") for r in rows)
    for png in ("learned_curves.png", "learned_paper_task.png", "learned_seed_curves.png"):
        assert (tmp_path / "figures" / png).read_bytes()[:4] == b"\x89PNG"
    assert "](figures/learned_curves.png)" in md  # linked from the markdown's own folder


def test_unknown_model_is_refused(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "scripts"))
    import learned_report

    with pytest.raises(SystemExit):
        learned_report.main(["--models", "nope", "--out-dir", str(tmp_path)])
    assert not list(tmp_path.iterdir())
