"""scripts/emulator.py starts the emulator, prints its port, and the real SDK can ping the motors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import dynamixel_sdk as sdk
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.hardware
def test_emulator_script_serves_the_sdk() -> None:
    proc = subprocess.Popen(
        [sys.executable, "scripts/emulator.py", "--duration", "4"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("emulator port: ")
        port = line.split(": ", 1)[1].strip()
        ph = sdk.PortHandler(port)
        assert ph.openPort() and ph.setBaudRate(57600)
        pk = sdk.PacketHandler(2.0)
        models = [pk.ping(ph, i)[0] for i in (1, 2, 3)]
        ph.closePort()
        assert models == [1060, 1060, 1060]
        out, _ = proc.communicate(timeout=20)
        assert "packets" in out and "\n3 " in out  # the three pings were served
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.hardware
def test_the_command_the_emulator_prints_runs(tmp_path: Path) -> None:
    """The emulator prints a run_hardware command for its port (with --home: a fresh emulator is a freshly
    powered boom); it runs as printed."""
    proc = subprocess.Popen(
        [sys.executable, "scripts/emulator.py", "--duration", "120"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline() for _ in range(3)]
        assert (
            lines[2].startswith("e.g.: python scripts/run_hardware.py --port /dev/") and "--home" in lines[2]
        )
        cmd = lines[2].split(": ", 1)[1].split()
        res = subprocess.run(
            [sys.executable, *cmd[1:], "--out", str(tmp_path)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert res.returncode == 0, res.stderr
        assert "1/1 trials reached the goal" in res.stdout
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.hardware
def test_factory_emulator_motors_share_id_1() -> None:
    proc = subprocess.Popen(
        [sys.executable, "scripts/emulator.py", "--factory", "--duration", "4"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        port = proc.stdout.readline().split(": ", 1)[1].strip()
        assert "factory defaults" in proc.stdout.readline()
        ph = sdk.PortHandler(port)
        assert ph.openPort() and ph.setBaudRate(57600)
        pk = sdk.PacketHandler(2.0)
        assert pk.ping(ph, 1)[1] == sdk.COMM_RX_CORRUPT  # three motors answer at once
        assert pk.ping(ph, 2)[1] == sdk.COMM_RX_TIMEOUT
        ph.closePort()
    finally:
        proc.kill()
        proc.wait()
