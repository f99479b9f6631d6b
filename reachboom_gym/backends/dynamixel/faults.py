"""Fault handling of the Dynamixel backend: the error it raises, bounded retries, the health check and
the safe stop's motor traffic.

Every function here talks to the bus and raises :class:`HardwareError` naming the motor and the fault;
:class:`~reachboom_gym.backends.dynamixel.backend.DynamixelBackend` owns the state and calls them.
"""

from __future__ import annotations

import time
from typing import Any

from reachboom_gym.backends.dynamixel.bus import ALERT_BIT, BusError, MotorBus
from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.dynamixel.control_table import decode_hardware_error

HEALTH_REGISTERS = ("Torque_Enable", "LED", "Hardware_Error_Status")


class HardwareError(RuntimeError):
    """The hardware was brought to a safe stop (torque off, log flushed); the message says why."""


def raise_if_port_lost(e: BusError) -> None:
    """Raise :class:`HardwareError` if ``e`` is a lost serial port (nothing to retry)."""
    if e.kind == "port":
        raise HardwareError(f"serial port lost: {e}") from None


class RetryingBus:
    """Single-register reads/writes of a :class:`MotorBus` with bounded retries (setup traffic)."""

    def __init__(self, bus: MotorBus, retries: int) -> None:
        self.bus = bus
        self.retries = retries

    def _call(self, fn: Any, *args: Any) -> Any:
        for attempt in range(self.retries + 1):
            try:
                return fn(*args)
            except BusError as e:
                if e.kind not in ("timeout", "corrupt") or attempt == self.retries:
                    raise
        raise AssertionError("unreachable")

    def ping(self, dxl_id: int) -> int:
        return int(self._call(self.bus.ping, dxl_id))

    def read(self, name: str, dxl_id: int) -> int:
        return int(self._call(self.bus.read, name, dxl_id))

    def write(self, name: str, dxl_id: int, value: int) -> None:
        self._call(self.bus.write, name, dxl_id, value)


def check_alerts(bus: MotorBus, cfg: DynamixelConfig, errors: dict[int, int]) -> None:
    """Raise :class:`HardwareError` with the decoded Hardware Error Status of every motor whose reply
    error byte (``errors``: id -> byte) carries the Alert bit."""
    alerted = [i for i, e in errors.items() if e & ALERT_BIT]
    if not alerted:
        return
    retrying = RetryingBus(bus, cfg.max_retries)
    names = {}
    for i in alerted:
        try:
            names[cfg.joints[cfg.ids.index(i)].name] = decode_hardware_error(
                retrying.read("Hardware_Error_Status", i)
            )
        except BusError:
            names[cfg.joints[cfg.ids.index(i)].name] = ["unreadable"]
    raise HardwareError(f"hardware error on {names}: the motor shut down (torque off)")


def _confirm(bus: MotorBus, name: str, dxl_id: int) -> int | None:
    """Re-read one register before acting on an alarming value of a group read.

    A late status packet of an earlier, timed-out request can pass for the reply of the next one;
    a reboot or a torque-off is declared only when a fresh single read (port cleared first, two
    tries) agrees. Returns None when neither try got a reply.
    """
    for _ in range(2):
        bus.recover()
        try:
            return bus.read(name, dxl_id)
        except BusError as e:
            raise_if_port_lost(e)
    return None


def check_health(bus: MotorBus, cfg: DynamixelConfig) -> tuple[dict[str, list[str]], list[int]] | None:
    """Torque on, no latched hardware error, boom homed (LED on), Bus Watchdog: two sync reads.

    Returns:
        (joint name -> decoded Hardware Error Status, all empty; the IDs whose Bus Watchdog has
        tripped), or None if a read failed transiently (the state reads carry their own retries).

    Raises:
        HardwareError: an Alert, a latched error, torque off, the boom rebooted, or the port lost.
    """
    try:
        res = bus.sync_read(HEALTH_REGISTERS)
        wd = bus.sync_read(("Bus_Watchdog",)) if cfg.bus_watchdog_units else None
    except BusError as e:
        raise_if_port_lost(e)
        return None
    check_alerts(bus, cfg, res.errors)
    ids, names = cfg.ids, [j.name for j in cfg.joints]
    boom_id = ids[2]
    if res.values[boom_id]["LED"] != 1 and _confirm(bus, "LED", boom_id) != 1:
        raise HardwareError(
            f"the boom motor (id {boom_id}) rebooted: its multi-turn position is lost; re-home the boom"
        )
    off = [
        names[k]
        for k, i in enumerate(ids)
        if res.values[i]["Torque_Enable"] != 1 and _confirm(bus, "Torque_Enable", i) != 1
    ]
    if off:
        raise HardwareError(f"torque went off on {off} (motor reboot or shutdown)")
    errors = [decode_hardware_error(res.values[i]["Hardware_Error_Status"]) for i in ids]
    status = dict(zip(names, errors, strict=True))
    hw = {k: v for k, v in status.items() if v}
    if hw:
        raise HardwareError(f"hardware error on {hw}")
    tripped = [i for i in ids if wd is not None and wd.values[i]["Bus_Watchdog"] == -1]
    return status, tripped


def tripped_watchdogs(bus: MotorBus, ids: tuple[int, ...]) -> list[int] | None:
    """The IDs whose Bus Watchdog has tripped (one sync read); None if the read failed transiently."""
    try:
        wd = bus.sync_read(("Bus_Watchdog",))
    except BusError as e:
        raise_if_port_lost(e)
        return None
    return [i for i in ids if wd.values[i]["Bus_Watchdog"] == -1]


def rearm_watchdogs(bus: MotorBus, cfg: DynamixelConfig) -> None:
    """Clear a tripped Bus Watchdog and re-arm it, on every motor.

    Per motor: Bus Watchdog 0 (clears the error; goal values writable again), Goal Velocity 0 (the
    register may still hold the command from before the trip), Profile Acceleration again (the stop
    applied it as 0), then the watchdog period.
    """
    retrying = RetryingBus(bus, cfg.max_retries)
    for j in cfg.joints:
        retrying.write("Bus_Watchdog", j.id, 0)
        retrying.write("Goal_Velocity", j.id, 0)
        retrying.write("Profile_Acceleration", j.id, j.profile_acceleration_units())
        retrying.write("Bus_Watchdog", j.id, cfg.bus_watchdog_units)


def stop_motors(bus: MotorBus, cfg: DynamixelConfig) -> str:
    """Goal Velocity 0 and torque off on every motor (5 tries each), close the port; never raises.

    Returns:
        What happened, for the ``safe_stop`` log row: the IDs that acknowledged both writes, or those
        that did not (port lost: their Bus Watchdog stops them, torque stays on).
    """
    done = []
    if bus.is_open:
        for i in cfg.ids:
            # both are tried even if the first fails
            acked = [_write_hard(bus, name, i, 0) for name in ("Goal_Velocity", "Torque_Enable")]
            if all(acked):
                done.append(i)
        bus.close()
    missing = [i for i in cfg.ids if i not in done]
    if not missing:
        return f"Goal Velocity 0 and torque off on ids {done}"
    return (
        f"torque-off not acknowledged by ids {missing} (port lost?): their Bus Watchdog "
        f"({cfg.bus_watchdog_s:g} s) stops them, torque stays on"
    )


def _write_hard(bus: MotorBus, name: str, dxl_id: int, value: int) -> bool:
    """Write one register with up to 5 tries, draining late replies between them; whether it was acked."""
    for attempt in range(5):
        bus.recover()
        try:
            bus.write(name, dxl_id, value)
            return True
        except BusError as e:
            if e.kind == "port":
                return False
            time.sleep(0.002 * (attempt + 1))  # let a late reply drain
        except Exception:  # noqa: BLE001
            return False
    return False
