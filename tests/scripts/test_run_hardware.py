"""scripts/run_hardware.py: the README's hardware commands as printed, repeated trials, one-line errors."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from reachboom_gym.backends.dynamixel.config import DynamixelConfig, prototype_config_path
from reachboom_gym.backends.emulator import EmulatorProcess

ROOT = Path(__file__).resolve().parents[2]
SMALL = os.environ.get("REACHBOOM_BUDGET", "full") == "small"

#: the commands the README prints (the second with an emulator's pty for the port)
README_EMULATED = "python scripts/run_hardware.py --emulate --policy mpc --episodes 3"
README_BOOM = "python scripts/run_hardware.py --port /dev/ttyUSB0 --home --policy mpc --episodes 10"


def _run(args: list[str], tmp_path: Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, *args, "--out", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def _as_printed(command: str, port: str | None = None) -> list[str]:
    """The README command's arguments, with the port replaced and (small budget) fewer trials."""
    args = command.split()[1:]
    if port is not None:
        args[args.index("--port") + 1] = port
    if SMALL:
        args[args.index("--episodes") + 1] = "2"
    return args


def _check_trials(tmp_path: Path, res: subprocess.CompletedProcess[str], n: int) -> list[dict[str, str]]:
    assert res.returncode == 0, res.stderr
    with open(tmp_path / "run_mpc_trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["trial"]) for r in rows] == list(range(1, n + 1))
    assert all(r["success"] == "True" and float(r["final_error_m"]) < 0.03 for r in rows), rows
    summary = json.loads((tmp_path / "run_mpc.json").read_text())
    assert summary["episodes_run"] == n and summary["successes"] == n and summary["error"] is None
    assert f"{n}/{n} trials reached the goal" in res.stdout
    return rows


@pytest.mark.hardware
def test_readme_command_on_a_fresh_emulator(tmp_path: Path) -> None:
    args = _as_printed(README_EMULATED)
    res = _run(args, tmp_path)
    _check_trials(tmp_path, res, int(args[args.index("--episodes") + 1]))


@pytest.mark.hardware
def test_readme_command_on_a_freshly_powered_boom(tmp_path: Path) -> None:
    """A fresh emulator stands for a boom just powered up (the boom motor's multi-turn count is lost):
    without --home the command refuses in one line naming --home; as printed it runs the trials."""
    with EmulatorProcess(DynamixelConfig.prototype()) as emu:
        args = _as_printed(README_BOOM, emu.port)
        no_home = [a for a in args if a != "--home"]
        res = _run(no_home, tmp_path / "no_home", timeout=60)
        assert res.returncode == 2 and "Traceback" not in res.stderr
        assert (
            res.stderr.count("\n") == 1
            and "--home" in res.stderr
            and "restarted since it was homed" in res.stderr
        )
        assert emu.torque_enabled() == [0, 0, 0]
        res = _run(args, tmp_path)
        _check_trials(tmp_path, res, int(args[args.index("--episodes") + 1]))
        assert emu.torque_enabled() == [0, 0, 0]  # close() at the end


@pytest.mark.hardware
def test_trials_with_pauses_longer_than_the_watchdog(tmp_path: Path) -> None:
    """--pause longer than the (emulator host's 0.5 s) Bus Watchdog: each later trial's reset clears it."""
    res = _run(
        [
            "scripts/run_hardware.py",
            "--emulate",
            "--policy",
            "pd",
            "--episodes",
            "3",
            "--max-steps",
            "8",
            "--pause",
            "0.8",
        ],
        tmp_path,
    )
    assert res.returncode == 0, res.stderr
    with open(tmp_path / "run_pd_trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["watchdog_recoveries"]) for r in rows] == [0, 1, 1]
    assert all(int(r["steps"]) == 8 and r["fault"] == "" for r in rows)
    with open(tmp_path / "run_pd.csv") as fh:
        log = list(csv.DictReader(fh))
    assert len([r for r in log if r["cycle"] not in ("-1", "")]) == 3 * 8 * 2  # 20 Hz: 2 cycles a step
    assert log[-1]["event"].startswith("safe_stop: close(); Goal Velocity 0 and torque off")


def _one_line_error(res: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1, res.stderr
    for n in needles:
        assert n in res.stderr, (n, res.stderr)


@pytest.mark.hardware
def test_config_and_port_errors_are_one_line(tmp_path: Path) -> None:
    base = ["scripts/run_hardware.py", "--policy", "pd", "--max-steps", "2"]
    _one_line_error(_run([*base, "--port", "/dev/ttyUSB9", "--home"], tmp_path), "'/dev/ttyUSB9'", "--port")
    bad = tmp_path / "bad.toml"
    bad.write_text(prototype_config_path().read_text().replace("rate_hz = 20", 'rate_hz = "fast"'))
    _one_line_error(
        _run([*base, "--emulate", "--config", str(bad)], tmp_path),
        str(bad),
        "[loop] rate_hz",
        "a number",
        "'fast'",
    )
    fast = tmp_path / "fast.toml"
    fast.write_text(prototype_config_path().read_text().replace("rate_hz = 20", "rate_hz = 50"))
    _one_line_error(
        _run([*base, "--emulate", "--config", str(fast)], tmp_path), "rate_hz <= 30", "115200 baud"
    )
    _one_line_error(
        _run([*base, "--emulate", "--config", str(tmp_path / "nope.toml")], tmp_path), "not found"
    )
    _one_line_error(_run([*base, "--emulate", "--episodes", "0"], tmp_path), "--episodes", "must be >= 1")
    _one_line_error(_run([*base, "--emulate", "--port", "/dev/ttyUSB0"], tmp_path), "--emulate or --port")


def test_missing_hardware_extra_names_the_install_command(tmp_path: Path) -> None:
    """Without dynamixel-sdk (hidden from the import system) the script says which extra to install."""
    code = (
        "import sys, runpy; sys.modules['dynamixel_sdk'] = None; "
        f"sys.argv = ['scripts/run_hardware.py', '--emulate', '--out', {str(tmp_path)!r}]; "
        "runpy.run_path('scripts/run_hardware.py', run_name='__main__')"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    _one_line_error(res, 'pip install -e ".[hardware]"', "dynamixel_sdk")
