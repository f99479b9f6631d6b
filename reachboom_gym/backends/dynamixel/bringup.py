"""Bringing the motors up: open the port, find and check the motors, write the registers, home the
boom, unwrap the gimbals' turn, torque on and arm the Bus Watchdog."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from reachboom_gym.backends.dynamixel.bus import BusError, MotorBus
from reachboom_gym.backends.dynamixel.calibration import JointCalibration
from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.dynamixel.control_table import (
    OPERATING_MODES,
    TICKS_PER_TURN,
    decode_hardware_error,
)
from reachboom_gym.backends.dynamixel.faults import HardwareError, RetryingBus
from reachboom_gym.backends.dynamixel.scan import scan_baud_rates

#: the XL430's Homing Offset range, ticks
HOMING_OFFSET_MAX = 1_044_479


def open_port(bus: MotorBus) -> None:
    """Open the serial port; a :class:`HardwareError` says how to find the adapter if it fails."""
    try:
        bus.open()
    except BusError as e:
        raise HardwareError(
            f"{e}; check the adapter is plugged in and pass its device with --port (ls /dev/ttyUSB* "
            "/dev/serial/by-id/*), or [bus] port in the config"
        ) from None


def bring_up(bus: MotorBus, cfg: DynamixelConfig, cals: Sequence[JointCalibration]) -> np.ndarray:
    """Check and configure the motors, leave them in velocity mode at rest with torque on.

    Pings every motor (model number), turns torque and watchdog off, refuses latched hardware errors and
    (``homing = "refuse"``) an unhomed boom, writes Return Delay, Operating Mode (velocity), Velocity
    Limit, Profile Acceleration and Goal Velocity 0, homes the boom if needed, then torque on and the
    Bus Watchdog armed.

    Returns:
        The tick offsets (3,) that put each gimbal's angle in (-pi, pi] (0 for the boom).
    """
    retrying = RetryingBus(bus, cfg.max_retries)
    for j in cfg.joints:
        try:
            model = retrying.ping(j.id)
        except BusError as e:
            if e.kind not in ("timeout", "corrupt"):
                raise
            raise _no_reply(bus, cfg, j.id, j.name, e) from None
        if model != cfg.model_number:
            raise HardwareError(
                f"motor {j.id} ({j.name}) has model number {model}, expected {cfg.model_number} (XL430-W250)"
            )
    for i in cfg.ids:
        retrying.write("Torque_Enable", i, 0)
        retrying.write("Bus_Watchdog", i, 0)
    errors = {j.name: decode_hardware_error(retrying.read("Hardware_Error_Status", j.id)) for j in cfg.joints}
    errors = {k: v for k, v in errors.items() if v}
    if errors:
        raise HardwareError(f"motors report hardware errors {errors}; power-cycle or reboot them first")
    boom = cfg.joints[2]
    homed = retrying.read("LED", boom.id) == 1
    if not homed and cfg.homing == "refuse":
        raise HardwareError(
            f"the boom motor (id {boom.id}) has restarted since it was homed (power-up or reboot): its "
            f"multi-turn position is unknown. Retract the boom to its home length ({cfg.home_length:g} m) "
            "and run again with --home (scripts) or homing = 'assume_home' (config)"
        )
    for j in cfg.joints:
        retrying.write("Return_Delay_Time", j.id, cfg.return_delay_us // 2)
        retrying.write("Operating_Mode", j.id, OPERATING_MODES["velocity"])
        retrying.write("Velocity_Limit", j.id, j.velocity_limit_units())
        retrying.write("Profile_Acceleration", j.id, j.profile_acceleration_units())
        retrying.write("Goal_Velocity", j.id, 0)
    if not homed:
        _home_boom(retrying, cfg, cals[2])
    ticks = [retrying.read("Present_Position", i) for i in cfg.ids]
    offsets = _gimbal_turns(ticks, cals)
    for i in cfg.ids:
        retrying.write("Torque_Enable", i, 1)
    if cfg.bus_watchdog_units:
        for i in cfg.ids:
            retrying.write("Bus_Watchdog", i, cfg.bus_watchdog_units)
    return offsets


def _no_reply(bus: MotorBus, cfg: DynamixelConfig, dxl_id: int, name: str, err: BusError) -> HardwareError:
    """Why motor ``dxl_id`` does not answer: it answers at another baud rate, or nothing does."""
    found = scan_baud_rates(bus, cfg.ids, skip=cfg.baudrate)
    here = f"motor {dxl_id} ({name}) does not answer at {cfg.baudrate} baud on {cfg.port}"
    if found:
        where = "; ".join(f"ids {ids} at {b} baud" for b, ids in found.items())
        best = max(found, key=lambda b: len(found[b]))
        return HardwareError(
            f"{here}, but {where}: set [bus] baudrate = {best} in the config (or switch the motors "
            "with scripts/setup_motors.py)"
        )
    return HardwareError(
        f"{here} ({err}), nor at any other baud rate: check the motors' 12 V supply and the bus cable, "
        "and their IDs with: python scripts/setup_motors.py --port PORT scan"
    )


def _home_boom(bus: RetryingBus, cfg: DynamixelConfig, cal: JointCalibration) -> None:
    """Take the boom to be at ``home_length``: set its Homing Offset, mark it homed (LED on)."""
    boom = cfg.joints[2]
    bus.write("Homing_Offset", boom.id, 0)
    raw = bus.read("Present_Position", boom.id)
    offset = round(cal.to_ticks(cfg.home_length)) - raw
    if abs(offset) > HOMING_OFFSET_MAX:
        raise HardwareError(f"homing offset {offset} ticks outside the XL430's +-{HOMING_OFFSET_MAX}")
    bus.write("Homing_Offset", boom.id, offset)
    bus.write("LED", boom.id, 1)


def _gimbal_turns(ticks: Sequence[int], cals: Sequence[JointCalibration]) -> np.ndarray:
    """Tick offsets (3,) picking each direct-drive gimbal's turn so that theta lies in (-pi, pi] (after
    power-up they read 0..4095)."""
    offsets = np.zeros(3)
    for k in range(2):
        cal = cals[k]
        if getattr(cal, "gear_ratio", 1.0) != 1.0:
            continue
        rel = ticks[k] - cal.zero_ticks  # type: ignore[union-attr]
        offsets[k] = -TICKS_PER_TURN * round(rel / TICKS_PER_TURN)
    return offsets
