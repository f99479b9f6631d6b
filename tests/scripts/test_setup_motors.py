"""scripts/setup_motors.py on an emulated bus of factory-default XL430s: IDs, baud switch, config, latency."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from reachboom_gym.backends.dynamixel.config import DynamixelConfig, prototype_config_path
from reachboom_gym.backends.emulator import EmulatorProcess
from reachboom_gym.backends.emulator.bus import FACTORY_MOTORS

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _setup(port: str, *args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "scripts/setup_motors.py", "--port", port, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
    )


@pytest.mark.hardware
def test_factory_motors_to_a_running_boom(tmp_path: Path) -> None:
    """Three motors as they leave the factory (all ID 1, 57600 baud, position mode): scan sees them
    collide; each gets its ID connected alone; configure switches the bus to 1 Mbaud and velocity mode
    and writes a config copy that the backend then runs at 50 Hz."""
    cfg = DynamixelConfig.prototype()
    with EmulatorProcess(cfg, motors=FACTORY_MOTORS) as emu:
        res = _setup(emu.port, "scan")
        assert res.returncode == 1 and "several motors answer at id 1 (57600 baud)" in res.stdout, res.stdout
        for k in range(3):
            emu.connect([k])  # plug in only joint k's motor
            res = _setup(emu.port, "set-id", "1", str(cfg.ids[k]))
            assert res.returncode == 0, res.stdout + res.stderr
            assert ("verified" if k else "already has id 1") in res.stdout
        emu.connect([0, 1, 2])
        assert [emu.motor_register(k, "ID") for k in range(3)] == [1, 2, 3]
        res = _setup(emu.port, "scan")
        assert res.returncode == 0 and "all of the config's motors answer at 57600 baud" in res.stdout
        assert res.stdout.count("XL430-W250   46 position") == 3

        boom = tmp_path / "boom.toml"
        res = _setup(emu.port, "configure", "--write-config", str(boom))
        assert res.returncode == 0, res.stdout + res.stderr
        assert "switched to 1000000 baud with torque off: ids [1, 2, 3] answer there" in res.stdout
        assert "not a USB-serial adapter" in res.stdout  # a pty has no latency timer
        for k, j in enumerate(cfg.joints):
            assert emu.motor_register(k, "Baud_Rate") == 3  # 1 Mbaud
            assert emu.motor_register(k, "Operating_Mode") == 1
            assert emu.motor_register(k, "Velocity_Limit") == j.velocity_limit_units()
            assert emu.motor_register(k, "Return_Delay_Time") == 0
            assert emu.motor_register(k, "Torque_Enable") == 0
        new = DynamixelConfig.from_toml(boom)
        assert (new.baudrate, new.rate_hz, new.port) == (1_000_000, 50.0, emu.port)
        assert new.joints == cfg.joints  # everything else as it was

        res = _setup(emu.port, "--config", str(boom), "scan")
        assert res.returncode == 0 and "all of the config's motors answer at 1000000 baud" in res.stdout
        res = _setup(emu.port, "scan")  # the shipped config still says 57600: scan names the fix
        assert res.returncode == 1 and "answer at 1000000 baud, the config says 57600" in res.stdout

        out = tmp_path / "run"
        run = subprocess.run(
            [
                sys.executable,
                "scripts/run_hardware.py",
                "--config",
                str(boom),
                "--home",
                "--policy",
                "pd",
                "--max-steps",
                "5",
                "--out",
                str(out),
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=180,
            env=ENV,
        )
        assert run.returncode == 0, run.stderr
        with open(out / "run_pd.csv") as fh:
            cycles = [r for r in csv.DictReader(fh) if r["cycle"] not in ("-1", "")]
        assert len(cycles) == 5 * 5  # 50 Hz: 5 cycles per 0.1 s step


def test_latency_timer_is_set_where_allowed(tmp_path: Path) -> None:
    """A USB-serial adapter's latency timer (a sysfs tree laid out like /sys/bus/usb-serial/devices)."""
    root = tmp_path / "sys"
    (root / "ttyUSB3").mkdir(parents=True)
    (root / "ttyUSB3" / "latency_timer").write_text("16\n")
    res = _setup("/dev/ttyUSB3", "--sysfs-root", str(root), "latency")
    assert res.returncode == 0 and "16 ms -> 1 ms" in res.stdout, res.stdout + res.stderr
    assert (root / "ttyUSB3" / "latency_timer").read_text().strip() == "1"
    res = _setup("/dev/ttyUSB3", "--sysfs-root", str(root), "latency")
    assert res.returncode == 0 and "latency timer of /dev/ttyUSB3: 1 ms" in res.stdout


def test_latency_timer_the_os_refuses_prints_the_command(tmp_path: Path) -> None:
    """Where the OS refuses the write, the one line that sets it. (A read-only sysctl file stands for
    the adapter's timer: the kernel refuses writes to it even for root.)"""
    ro = Path("/proc/sys/kernel/ngroups_max")
    if not ro.exists():
        pytest.skip("no read-only sysctl file to stand for a protected latency timer")
    root = tmp_path / "sys"
    (root / "ttyUSB4").mkdir(parents=True)
    (root / "ttyUSB4" / "latency_timer").symlink_to(ro)
    res = _setup("/dev/ttyUSB4", "--sysfs-root", str(root), "latency")
    path = root / "ttyUSB4" / "latency_timer"
    assert res.returncode == 1, res.stdout + res.stderr
    assert "cannot be set here" in res.stdout and f"run: echo 1 | sudo tee {path}" in res.stdout


def _one_line(res: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert res.returncode == 2 and "Traceback" not in res.stderr and res.stderr.count("\n") == 1, res.stderr
    for n in needles:
        assert n in res.stderr, (n, res.stderr)


@pytest.mark.hardware
def test_errors_are_one_line(tmp_path: Path) -> None:
    _one_line(_setup("/dev/ttyUSB9", "scan"), "'/dev/ttyUSB9'", "--port")
    _one_line(_setup("/dev/ttyUSB9", "configure", "--baud", "250000"), "--baud", "1000000")
    _one_line(_setup("/dev/ttyUSB9", "set-id", "1", "300"), "0..252")
    bad = tmp_path / "bad.toml"
    bad.write_text(prototype_config_path().read_text().replace("id = 3", 'id = "three"'))
    _one_line(_setup("/dev/ttyUSB9", "--config", str(bad), "scan"), str(bad), "[joints.d3] id", "an integer")
    code = (
        "import sys, runpy; sys.modules['dynamixel_sdk'] = None; "
        "sys.argv = ['scripts/setup_motors.py', '--port', '/dev/ttyUSB0', 'scan']; "
        "runpy.run_path('scripts/setup_motors.py', run_name='__main__')"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, env=ENV)
    _one_line(res, 'pip install -e ".[hardware]"')
