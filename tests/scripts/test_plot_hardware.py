"""scripts/plot_hardware.py turns a backend log (and a plan) into a Fig. 10-11 style PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reachboom_gym.backends.dynamixel.backend import DynamixelBackend
from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.dynamixel.runner import save_plan_csv
from reachboom_gym.backends.emulator import EmulatorProcess

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.hardware
def test_plot_hardware_smoke(tmp_path: Path) -> None:
    import importlib.util

    cfg = DynamixelConfig.prototype(
        homing="assume_home", baudrate=1_000_000, latency_timer_ms=4.0, rate_hz=50.0
    )
    log = tmp_path / "log.csv"
    with EmulatorProcess(cfg) as emu, DynamixelBackend(cfg, port=emu.port, log_path=log) as be:
        be.reset(np.array([0.0, 0.0, 0.15, 0, 0, 0]))
        for _ in range(4):
            be.step(np.array([0.05, 0.0, 0.3]))
    states = np.zeros((5, 6))
    states[:, 2] = 0.15 + 0.15 * np.arange(5) ** 2 * 0.01
    plan = save_plan_csv(states, np.zeros((4, 3)), 0.1, tmp_path / "plan.csv")
    spec = importlib.util.spec_from_file_location("plot_hardware", ROOT / "scripts" / "plot_hardware.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "fig.png"
    assert mod.main([str(log), "--plan", str(plan), "--out", str(out), "--timing"]) == 0
    assert out.stat().st_size > 10_000
    assert (tmp_path / "fig_timing.png").stat().st_size > 10_000
    with pytest.raises(SystemExit):
        mod.main([])  # the log argument is required
    assert mod.main([str(tmp_path / "missing.csv")]) == 2  # one line, no traceback
    assert mod.main([str(plan)]) == 2  # a plan is not a backend log
