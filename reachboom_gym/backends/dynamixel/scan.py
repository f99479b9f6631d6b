"""Find motors on a bus: which IDs answer at which baud rate, and what each one is set to.

Used by :mod:`scripts.setup_motors` and by the backend's error messages (a motor that does not answer at
the configured baud rate is looked for at the others).
"""

from __future__ import annotations

from dataclasses import dataclass

from reachboom_gym.backends.dynamixel.budget import SDK_BAUD_RATES
from reachboom_gym.backends.dynamixel.bus import BusError, MotorBus
from reachboom_gym.backends.dynamixel.control_table import (
    BAUD_RATES,
    OPERATING_MODES,
    XL430_W250_MODEL_NUMBER,
    decode_hardware_error,
)

_MODE_NAMES = {v: k for k, v in OPERATING_MODES.items()}
MODEL_NAMES = {XL430_W250_MODEL_NUMBER: "XL430-W250"}


@dataclass(frozen=True)
class MotorInfo:
    """One motor found on the bus.

    Attributes:
        id: its ID; baudrate: the bit rate it answered at; model: Model Number (1060: XL430-W250);
        firmware: Firmware Version; mode: Operating Mode name; torque: Torque Enable;
        errors: Hardware Error Status names; velocity_limit: Velocity Limit (0.229 rpm units);
        return_delay_us: Return Delay Time, us.
    """

    id: int
    baudrate: int
    model: int
    firmware: int
    mode: str
    torque: int
    errors: tuple[str, ...]
    velocity_limit: int
    return_delay_us: int

    @property
    def model_name(self) -> str:
        """A readable model name (the number when unknown)."""
        return MODEL_NAMES.get(self.model, f"model {self.model}")


def scan_ids(bus: MotorBus, ids: tuple[int, ...] | list[int], tries: int = 2) -> dict[int, str]:
    """Unicast PING of ``ids`` at the bus's present baud rate: {id: "ok" | "collision"} of those that answer.

    Each ID gets up to ``tries`` pings (a reply lost to a busy host is not a missing motor); replies
    that are corrupt every time are what two motors sharing an ID give.
    """
    out: dict[int, str] = {}
    for i in ids:
        corrupt = False
        for _ in range(tries):
            bus.recover()
            try:
                bus.ping(i)
                out[i] = "ok"
                break
            except BusError as e:
                if e.kind == "port":
                    raise
                corrupt |= e.kind == "corrupt"
        if i not in out and corrupt:
            out[i] = "collision"
    return out


def scan_baud_rates(
    bus: MotorBus,
    ids: tuple[int, ...] | list[int],
    skip: int | None = None,
    bauds: tuple[int, ...] = SDK_BAUD_RATES,
) -> dict[int, list[int]]:
    """{baud: [ids answering]} over ``bauds`` (but ``skip``); the bus is left at its original baud."""
    start = bus.baudrate
    found: dict[int, list[int]] = {}
    try:
        for b in bauds:
            if b == skip:
                continue
            bus.set_baudrate(b)
            hit = sorted(scan_ids(bus, ids))
            if hit:
                found[b] = hit
    finally:
        try:
            bus.set_baudrate(start)
        except BusError:
            pass
    return found


def describe(bus: MotorBus, dxl_id: int) -> MotorInfo:
    """Read what motor ``dxl_id`` is set to (at the bus's present baud rate)."""
    model = bus.ping(dxl_id)
    mode = bus.read("Operating_Mode", dxl_id)
    return MotorInfo(
        id=dxl_id,
        baudrate=BAUD_RATES.get(bus.read("Baud_Rate", dxl_id), 0),
        model=model,
        firmware=bus.read("Firmware_Version", dxl_id),
        mode=_MODE_NAMES.get(mode, f"mode {mode}"),
        torque=bus.read("Torque_Enable", dxl_id),
        errors=tuple(decode_hardware_error(bus.read("Hardware_Error_Status", dxl_id))),
        velocity_limit=bus.read("Velocity_Limit", dxl_id),
        return_delay_us=2 * bus.read("Return_Delay_Time", dxl_id),
    )


def scan_bus(bus: MotorBus, bauds: tuple[int, ...] = SDK_BAUD_RATES) -> tuple[list[MotorInfo], list[str]]:
    """Broadcast-ping at every baud rate and describe each motor found: (motors, problems).

    ``problems`` names what a scan can see is wrong, e.g. several motors answering for one ID.
    """
    start = bus.baudrate
    motors: list[MotorInfo] = []
    problems: list[str] = []
    try:
        for b in bauds:
            bus.set_baudrate(b)
            bus.recover()
            answered = bus.broadcast_ping()
            for i in sorted(answered):
                try:
                    motors.append(describe(bus, i))
                except BusError as e:
                    if e.kind == "port":
                        raise
                    problems.append(
                        f"id {i} at {b} baud answers a ping but not reads ({e}): several motors share it?"
                    )
            if not answered and scan_ids(bus, [1]).get(1) == "collision":
                problems.append(
                    f"several motors answer at id 1 ({b} baud), as they leave the factory: connect them "
                    "one at a "
                    "time and give each its id with set-id"
                )
    finally:
        try:
            bus.set_baudrate(start)
        except BusError:
            pass
    return motors, problems


__all__ = ["MotorInfo", "describe", "scan_bus", "scan_baud_rates", "scan_ids"]
