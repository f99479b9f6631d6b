"""scripts/robustness.py: a tiny grid end to end, and a run killed mid-way resumes without redoing cells."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import robustness as script  # noqa: E402


def test_script_smoke(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    rc = script.main(
        [
            "--policies",
            "pd_saturated,scp",
            "--perturbations",
            "delay,hysteresis",
            "--levels",
            "1",
            "--no-combined",
            "--goals",
            "2",
            "--workers",
            "1",
            "--out-dir",
            str(tmp_path),
            "--fig-dir",
            str(tmp_path / "fig"),
            "--no-progress",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "nominal" in out and "hysteresis" in out and "6 cells" in out
    data = json.loads((tmp_path / "robustness.json").read_text())
    assert len(data["cells"]) == 6 and data["config"]["goals"] == 2
    assert (tmp_path / "fig" / "robustness_success.png").exists()
    assert "| delay | 1 |" in (tmp_path / "robustness.md").read_text()


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def _run_until(argv: list[str], env: dict[str, str], cells: Path, lines: int, sig: int) -> int:
    """Start the script, wait for ``lines`` finished cells, send ``sig``; returns its exit code."""
    # A shell without job control starts background jobs with SIGINT ignored, and a child inherits
    # that (CI may run us so): restore the default so the script gets its KeyboardInterrupt.
    proc = subprocess.Popen(
        argv,
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 300
    while len(_lines(cells)) < lines and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(sig)
    return proc.wait(timeout=30)  # an interrupted pool stops its workers at once


def test_interrupted_runs_resume_without_redoing_cells(tmp_path: Path) -> None:
    cells = tmp_path / "cells.jsonl"
    argv = [
        sys.executable,
        str(ROOT / "scripts" / "robustness.py"),
        "--policies",
        "mpc",
        "--perturbations",
        "push,deploy_rate,hysteresis,quantization,hysteresis_encoder,friction,plant_model,param_mismatch",
        "--levels",
        "0.5",
        "--no-combined",
        "--goals",
        "6",
        "--cells",
        str(cells),
        "--out-dir",
        str(tmp_path),
        "--fig-dir",
        str(tmp_path / "fig"),
        "--no-progress",
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    _run_until(argv + ["--workers", "1"], env, cells, 1, signal.SIGKILL)  # killed hard, in process
    first = _lines(cells)
    assert 1 <= len(first) < 9, "the run should have been killed mid-way"
    rc = _run_until(argv + ["--workers", "2"], env, cells, len(first) + 1, signal.SIGINT)  # Ctrl-C, pool
    second = _lines(cells)
    assert len(second) < 9, "the second run should have been interrupted with cells left (9 in the grid)"
    assert rc != 0 and second[: len(first)] == first
    res = subprocess.run(
        argv + ["--workers", "2"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, res.stderr
    after = _lines(cells)
    assert after[: len(second)] == second  # finished cells untouched ...
    keys = [json.loads(x)["key"] for x in after]
    assert len(keys) == 9 and len(set(keys)) == 9  # ... and never run twice
    assert "9 cells" in res.stdout


def test_script_runs_the_stress_grid_for_the_mpc_policies(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    argv = [
        "--policies",
        "mpc,pd_saturated",
        "--perturbations",
        "push",
        "--no-combined",
        "--goals",
        "1",
    ]
    argv += [
        "--workers",
        "1",
        "--out-dir",
        str(tmp_path),
        "--fig-dir",
        str(tmp_path / "fig"),
        "--no-progress",
    ]
    assert script.main(argv) == 0
    out = capsys.readouterr().out
    assert "11 cells" in out  # 2 policies x (nominal + 3 envelope levels) + mpc x 3 stress levels
    data = json.loads((tmp_path / "robustness.json").read_text())
    stress = [c for c in data["cells"] if c["grid"] == "stress"]
    assert {c["policy"] for c in stress} == {"mpc"}
    assert {c["level"] for c in stress} == {0.03, 0.1, 0.3}
    assert data["config"]["stress_policies"] == ["mpc"]
    assert (tmp_path / "fig" / "robustness_breaking_points.png").exists()
    summary = (tmp_path / "robustness_summary.md").read_text()
    assert "### Target: SCP-MPC" in summary and "| mpc |" in summary and "robustness.md" in summary
    assert script.main(argv + ["--no-stress", "--cells", str(tmp_path / "other.jsonl")]) == 0
    assert "8 cells" in capsys.readouterr().out


def test_combined_cells_from_the_command_line(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    argv = ["--policies", "pd_saturated", "--perturbations", "none", "--goals", "2", "--workers", "1"]
    argv += ["--perturb", "sensor_noise=0.003,delay=1", "--perturb", "friction=0.25,push=0.012"]
    argv += ["--out-dir", str(tmp_path), "--fig-dir", str(tmp_path / "fig"), "--no-progress"]
    assert script.main(argv) == 0
    out = capsys.readouterr().out
    assert "3 cells" in out and "delay=1,sensor_noise=0.003" in out and "friction=0.25,push=0.012" in out
    data = json.loads((tmp_path / "robustness.json").read_text())
    assert [c["grid"] for c in data["cells"]] == ["default", "combined", "combined"]
    assert data["config"]["combined"] == [
        [["sensor_noise", 0.003], ["delay", 1.0]],
        [["friction", 0.25], ["push", 0.012]],
    ]
    md = (tmp_path / "robustness.md").read_text()
    assert "## Combined perturbations" in md and "| friction=0.25,push=0.012 |" in md


def test_a_bad_combination_is_one_error_line() -> None:
    for spec, needle in (
        ("delay=1,wind=2", "unknown perturbation 'wind'"),
        ("delay2", "name=level"),
        ("hysteresis=1,hysteresis_encoder=1", "'boom' stage"),
    ):
        res = subprocess.run(
            [sys.executable, str(ROOT / "scripts" / "robustness.py"), "--perturb", spec, "--goals", "1"],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert res.returncode == 2 and res.stderr.strip().count("\n") == 0, res.stderr
        assert res.stderr.startswith("robustness.py: error:") and needle in res.stderr
