"""The bus budget: what a loop costs on the wire, and the refusal at open (no hardware needed)."""

from __future__ import annotations

import pytest

from reachboom_gym.backends.dynamixel.budget import (
    MAX_BUS_LOAD,
    bus_budget,
    check_bus_budget,
    max_rate_hz,
    min_baudrate,
)
from reachboom_gym.backends.dynamixel.config import DynamixelConfig


def test_the_shipped_config_fits_its_bus() -> None:
    cfg = DynamixelConfig.prototype()
    b = check_bus_budget(cfg.rate_hz, cfg.baudrate, 0.1, 3, cfg.return_delay_us)
    assert b.fits and b.load == pytest.approx((2 * 109 + 124) * 10 / 57600 / 0.1)
    assert b.cycle_s == pytest.approx(109 * 10 / 57600)


def test_rates_and_baud_rates() -> None:
    assert max_rate_hz(57600, dt=0.1) == 30.0 and max_rate_hz(1_000_000, dt=0.1) == 720.0
    assert 30.0 < max_rate_hz(57600) < 31.0
    assert min_baudrate(20.0) == 57600 and min_baudrate(50.0) == 115200 and min_baudrate(100.0) == 1_000_000
    assert min_baudrate(5000.0) is None
    assert bus_budget(max_rate_hz(57600), 57600).load == pytest.approx(MAX_BUS_LOAD)
    # the motors' Return Delay Time counts: 500 us per reply at 1 Mbaud
    assert bus_budget(50, 1_000_000, return_delay_us=500).cycle_s == pytest.approx(1.09e-3 + 1.5e-3)


def test_refusal_names_the_rate_that_fits_and_the_baud_that_carries() -> None:
    with pytest.raises(
        ValueError, match=r"rate_hz = 50 needs 116 %.*rate_hz <= 30 \(with dt = 0.1 s\).*115200 baud"
    ):
        check_bus_budget(50.0, 57600, 0.1)
    with pytest.raises(ValueError, match=r"rate_hz <= 20 \(with dt = 0.05 s\)"):
        check_bus_budget(50.0, 57600, 0.05)
    with pytest.raises(ValueError, match="no XL430 baud rate carries 5000 Hz"):
        check_bus_budget(5000.0, 1_000_000, 0.1)
    with pytest.raises(ValueError, match="rate_hz must be > 0"):
        bus_budget(0.0, 57600)
