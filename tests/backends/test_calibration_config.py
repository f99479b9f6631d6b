"""Calibrations (linear, lookup, hysteresis) and the TOML config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from reachboom_gym.backends.dynamixel.calibration import (
    HysteresisBoomCalibration,
    LinearBoomCalibration,
    LookupBoomCalibration,
    RevoluteCalibration,
    read_calibration_csv,
)
from reachboom_gym.backends.dynamixel.config import DynamixelConfig, prototype_config_path

DATA = Path(__file__).resolve().parents[2] / "reachboom_gym" / "backends" / "dynamixel" / "data"


def test_prototype_values() -> None:
    cfg = DynamixelConfig.prototype()
    assert cfg.baudrate == 57600
    t1, t2, d3 = cfg.joints
    assert t1.calibration.to_joint(1556) == 0.0 and t1.calibration.to_joint(1556 + 1024) == pytest.approx(
        np.pi / 2
    )
    assert t2.calibration.to_joint(2780) == 0.0 and t2.calibration.slope(0) > 0
    assert d3.calibration.to_joint(300) == pytest.approx(0.2)
    assert d3.calibration.to_joint(1300) == pytest.approx(0.2 + 1000 * 4.12e-5)
    assert d3.calibration.length_per_turn == pytest.approx(0.16875, abs=1e-4)
    # 0.17 m/s of boom needs 264 velocity units (60.5 rpm), within the XL430's 265 default
    assert d3.velocity_limit_units() == 264


@given(st.floats(-5000, 5000), st.sampled_from([1, -1]), st.floats(0.5, 3.0))
def test_revolute_round_trip(ticks: float, direction: int, gear: float) -> None:
    cal = RevoluteCalibration(1556, direction, gear)
    assert cal.to_ticks(cal.to_joint(ticks)) == pytest.approx(ticks, abs=1e-6)


@given(st.floats(0.05, 2.0))
def test_linear_round_trip(d: float) -> None:
    cal = LinearBoomCalibration()
    assert cal.to_joint(cal.to_ticks(d)) == pytest.approx(d, abs=1e-12)


def test_lookup_from_csv_is_monotone_and_inverts() -> None:
    ticks, lengths = read_calibration_csv(DATA / "extending.csv")
    assert ticks.size == 46 and lengths.max() == pytest.approx(0.938)
    cal = LookupBoomCalibration.from_csv("extending.csv")
    assert np.all(np.diff(cal.lengths) > 0)
    for d in np.linspace(0.2, 0.93, 20):
        assert cal.to_joint(cal.to_ticks(d)) == pytest.approx(d, abs=1e-9)
    # close to the measurements (passes differ by a few mm)
    assert cal.to_joint(10000) == pytest.approx(0.526, abs=0.005)
    assert cal.to_joint(20000) == pytest.approx(0.937, abs=0.005)
    # the non-linear start: flatter than the authors' linear fit near full retraction
    assert cal.slope(500) < 0.6 * 4.12e-5
    assert cal.slope(15000) == pytest.approx(4.12e-5, rel=0.15)


def test_lookup_extrapolation_policy() -> None:
    t, d = read_calibration_csv(DATA / "extending.csv")
    strict = LookupBoomCalibration.from_samples(t, d, extrapolate=False)
    with pytest.raises(ValueError, match="outside the calibrated range"):
        strict.to_joint(-500)
    loose = LookupBoomCalibration.from_samples(t, d)
    assert loose.to_joint(0) < loose.to_joint(300)


def test_hysteresis_play_operator() -> None:
    cal = HysteresisBoomCalibration.from_csv()
    cal.reset_state(cal.extend.to_joint(10000))
    up = cal.measure(12000)
    assert up == pytest.approx(cal.extend.to_joint(12000))
    held = cal.measure(11000)  # reversing inside the band: the length holds
    assert held == pytest.approx(up)
    down = cal.measure(6000)  # far enough: rides the retracting curve
    assert down == pytest.approx(cal.retract.to_joint(6000))
    assert cal.retract.to_joint(10000) - cal.extend.to_joint(10000) > 0.05  # several cm of hysteresis


def test_config_rejects_unknown_and_bad_values(tmp_path: Path) -> None:
    text = prototype_config_path().read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("max_retries = 3", "max_retries = 3\nmax_retrys = 4"))
    with pytest.raises(ValueError, match="max_retrys"):
        DynamixelConfig.from_toml(bad)
    bad.write_text(text.replace("baudrate = 57600", "baudrate = 12345"))
    with pytest.raises(ValueError, match="12345"):
        DynamixelConfig.from_toml(bad)
    bad.write_text(text.replace("id = 2", "id = 1"))
    with pytest.raises(ValueError, match="distinct"):
        DynamixelConfig.from_toml(bad)
    bad.write_text(text.replace("velocity_limit = 0.17", "velocity_limit = 1.0"))
    with pytest.raises(ValueError, match="1023"):
        DynamixelConfig.from_toml(bad)
    bad.write_text(text.replace("bus_watchdog_ms = 100", "bus_watchdog_ms = 30"))
    with pytest.raises(ValueError, match="0.02"):
        DynamixelConfig.from_toml(bad)
    bad.write_text(text.replace("max_lag_ms = 100", "max_lag_ms = -5"))
    with pytest.raises(ValueError, match="max_lag_s"):
        DynamixelConfig.from_toml(bad)
    bad.write_text(text.replace("realtime_priority = 0", "realtime_priority = 120"))
    with pytest.raises(ValueError, match=r"realtime_priority.*\[0, 99\]"):
        DynamixelConfig.from_toml(bad)
    assert DynamixelConfig.prototype().max_lag_s == 0.1
    with pytest.raises(ValueError, match="not found"):
        DynamixelConfig.from_toml(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="unknown config overrides"):
        DynamixelConfig.prototype(prot="x")


def test_config_lookup_and_hysteresis_tables(tmp_path: Path) -> None:
    text = prototype_config_path().read_text()
    f = tmp_path / "lookup.toml"
    f.write_text(
        text.replace('calibration = "linear"', 'calibration = "lookup"\ntable = "extending.csv"')
        .replace("ref_ticks = 300\n", "")
        .replace("ref_length = 0.2           # m at ref_ticks\n", "")
        .replace("length_per_tick = 4.12e-5  # m\n", "")
    )
    cfg = DynamixelConfig.from_toml(f)
    assert isinstance(cfg.joints[2].calibration, LookupBoomCalibration)
    # the flat start of the curve needs more motor speed for the same boom speed: rejected
    assert cfg.joints[2].velocity_limit_units() > 264
