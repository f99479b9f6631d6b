"""XL430 control table and unit conversions: laws both ways, known values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from reachboom_gym.backends.dynamixel import control_table as ct
from reachboom_gym.backends.dynamixel import units


def test_known_values() -> None:
    assert ct.XL430_CONTROL_TABLE["Goal_Velocity"] == (104, 4)
    assert ct.XL430_CONTROL_TABLE["Present_Position"] == (132, 4)
    assert ct.XL430_CONTROL_TABLE["Bus_Watchdog"] == (98, 1)
    assert ct.XL430_W250_MODEL_NUMBER == 1060
    # 4096 ticks = one turn; 265 velocity units = 60.685 rpm; 1000 load units = 100 %
    assert 4096 * units.RAD_PER_TICK == pytest.approx(2 * np.pi)
    assert 265 * ct.RPM_PER_VELOCITY_UNIT == pytest.approx(60.685)
    assert units.RAD_S_PER_VELOCITY_UNIT == pytest.approx(0.229 * 2 * np.pi / 60)
    assert units.load_units_to_fraction(-1000) == pytest.approx(-1.0)
    assert units.load_units_to_fraction(500) * 1.5 == pytest.approx(0.75)
    assert units.RAD_S2_PER_ACCEL_UNIT == pytest.approx(214.577 * 2 * np.pi / 3600)


def test_registers_do_not_overlap() -> None:
    spans = sorted(ct.XL430_CONTROL_TABLE.values())
    for (a, s), (b, _) in zip(spans, spans[1:], strict=False):
        assert a + s <= b


@given(st.sampled_from([1, 2, 4]), st.data())
def test_signed_round_trip(size: int, data: st.DataObject) -> None:
    lo, hi = -(1 << (8 * size - 1)), (1 << (8 * size - 1)) - 1
    v = data.draw(st.integers(lo, hi))
    assert ct.to_signed(ct.to_unsigned(v, size), size) == v


def test_to_unsigned_rejects_overflow() -> None:
    with pytest.raises(ValueError, match="does not fit"):
        ct.to_unsigned(1 << 32, 4)


def test_decode_hardware_error() -> None:
    assert ct.decode_hardware_error(0) == []
    assert ct.decode_hardware_error(0b100101) == ["input_voltage", "overheating", "overload"]
    assert ct.decode_hardware_error(0x40) == ["bit6"]
    with pytest.raises(ValueError, match="0..255"):
        ct.decode_hardware_error(300)


def test_unknown_register_names_choices() -> None:
    with pytest.raises(ValueError, match="Goal_Velocity"):
        ct.register("Goal_Speed")
