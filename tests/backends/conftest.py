"""Fixtures: the prototype config tuned for the emulator, and an emulator per test."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.emulator import EmulatorProcess

BUDGET = os.environ.get("REACHBOOM_BUDGET", "full")


@pytest.fixture
def hw_config() -> DynamixelConfig:
    """The prototype config on a 1 Mbaud bus (the prototype's 57600 baud carries 20 Hz at most 30 Hz),
    with a short USB latency term (the pty has none), homing allowed, the 50 Hz loop, and a 300 ms
    Bus Watchdog: the emulator shares a possibly busy CPU, whose scheduler stalls a real bus would not
    see."""
    return DynamixelConfig.prototype(
        homing="assume_home",
        baudrate=1_000_000,
        latency_timer_ms=8.0,
        max_retries=5,
        rate_hz=50.0,
        bus_watchdog_s=0.3,
    )


@pytest.fixture
def emulator(hw_config: DynamixelConfig) -> Iterator[EmulatorProcess]:
    """A fresh emulator with the boom at the rock-grasp start [0, 0, 0.15]."""
    with EmulatorProcess(hw_config, q0=(0.0, 0.0, 0.15)) as emu:
        yield emu


@pytest.fixture
def emulator_factory() -> Iterator[EmulatorProcess]:
    """Three motors as they leave the factory: all ID 1 at 57600 baud."""
    from reachboom_gym.backends.emulator.bus import FACTORY_MOTORS

    with EmulatorProcess(DynamixelConfig.prototype(), motors=FACTORY_MOTORS) as emu:
        yield emu
