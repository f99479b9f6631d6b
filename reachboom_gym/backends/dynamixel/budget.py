"""The bus budget: how much of the serial line the control loop needs, and what rate a baud rate carries.

Protocol 2.0 on the wire (10 bits per byte: start, 8 data, stop), for ``n`` motors:

* one cycle = Goal Velocity ``GroupSyncWrite`` (14 + 5 n bytes) + state ``GroupSyncRead`` instruction
  (14 + n) + n status replies of Present Load/Velocity/Position (11 + 10 bytes each): 109 bytes for
  three motors, 18.9 ms at 57600 baud, 1.09 ms at 1 Mbaud;
* the health check after a step, at most every ``HEALTH_PERIOD_S`` = 0.1 s: a sync read of Torque
  Enable..Hardware Error Status (7 bytes) and one of Bus Watchdog (1 byte): 124 bytes;
* each reply also waits the motors' Return Delay Time.

A loop fits when, over one health period, its cycles and one health check take at most
:data:`MAX_BUS_LOAD` of the wire time; the rest is left to the host's turnaround and the USB adapter.
Not counted (the host cannot know it): the USB adapter's latency timer, which can hold each reply for
up to its setting (FTDI default 16 ms; ``scripts/setup_motors.py`` sets it to 1 ms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from reachboom_gym.backends.dynamixel.control_table import BAUD_RATES

#: the health check runs after a step at most this often, s
HEALTH_PERIOD_S = 0.1
#: the share of the wire a loop may use (the rest: host turnaround, USB adapter, retries)
MAX_BUS_LOAD = 0.8
#: bits per byte on the wire (8N1)
BITS_PER_BYTE = 10
#: register bytes of one state read (Present Load 2 + Present Velocity 4 + Present Position 4)
STATE_BYTES = 10
#: register bytes of the health check's two reads (Torque Enable .. Hardware Error Status; Bus Watchdog)
HEALTH_READS = (7, 1)
#: the baud rates the dynamixel-sdk's PortHandler opens (the XL430's 4.5 Mbaud it refuses)
SDK_BAUD_RATES = tuple(b for b in sorted(BAUD_RATES.values()) if b != 4_500_000)


def sync_read_bytes(n_motors: int, data_bytes: int) -> int:
    """Bytes of one GroupSyncRead: the instruction (14 + n) and n status replies (11 + data each)."""
    return 14 + n_motors + n_motors * (11 + data_bytes)


def cycle_bytes(n_motors: int = 3) -> int:
    """Bytes of one control cycle: the Goal Velocity sync write (14 + 5 n) and the state sync read."""
    return 14 + 5 * n_motors + sync_read_bytes(n_motors, STATE_BYTES)


def health_bytes(n_motors: int = 3) -> int:
    """Bytes of one health check (two sync reads)."""
    return sum(sync_read_bytes(n_motors, b) for b in HEALTH_READS)


@dataclass(frozen=True)
class BusBudget:
    """What a loop costs on the wire.

    Attributes:
        rate_hz: loop rate, Hz.
        baudrate: bus speed, bit/s.
        cycle_s: one cycle's wire time (replies' return delay included), s.
        health_s: one health check's wire time, s.
        load: share of the wire used over one health period (cycles + one health check).
    """

    rate_hz: float
    baudrate: int
    cycle_s: float
    health_s: float
    load: float

    @property
    def fits(self) -> bool:
        """Whether the load is within :data:`MAX_BUS_LOAD`."""
        return self.load <= MAX_BUS_LOAD + 1e-12


def bus_budget(rate_hz: float, baudrate: int, n_motors: int = 3, return_delay_us: float = 0.0) -> BusBudget:
    """The wire time of a loop at ``rate_hz`` (Hz) on a bus at ``baudrate`` (bit/s), see the module doc."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
    if baudrate <= 0:
        raise ValueError(f"baudrate must be > 0, got {baudrate!r}")
    byte_s = BITS_PER_BYTE / baudrate
    delay = n_motors * return_delay_us * 1e-6
    cycle = cycle_bytes(n_motors) * byte_s + delay
    health = health_bytes(n_motors) * byte_s + len(HEALTH_READS) * delay
    window = max(HEALTH_PERIOD_S, 1.0 / rate_hz)
    load = (rate_hz * window * cycle + health) / window
    return BusBudget(float(rate_hz), int(baudrate), cycle, health, load)


def max_rate_hz(
    baudrate: int, n_motors: int = 3, return_delay_us: float = 0.0, dt: float | None = None
) -> float:
    """The fastest loop rate (Hz) the bus carries within :data:`MAX_BUS_LOAD`.

    With ``dt`` (the env's control period, s) the fastest rate with a whole number of cycles per step.
    """
    b = bus_budget(1.0 / HEALTH_PERIOD_S, baudrate, n_motors, return_delay_us)
    top = (MAX_BUS_LOAD * HEALTH_PERIOD_S - b.health_s) / b.cycle_s / HEALTH_PERIOD_S
    if dt is not None:
        top = math.floor(top * dt + 1e-9) / dt
    return max(0.0, top)


def min_baudrate(rate_hz: float, n_motors: int = 3, return_delay_us: float = 0.0) -> int | None:
    """The slowest XL430 baud rate the SDK opens that carries a loop at ``rate_hz`` (None: none does)."""
    for b in SDK_BAUD_RATES:
        if bus_budget(rate_hz, b, n_motors, return_delay_us).fits:
            return b
    return None


def check_bus_budget(
    rate_hz: float, baudrate: int, dt: float, n_motors: int = 3, return_delay_us: float = 0.0
) -> BusBudget:
    """The budget of the loop, or ``ValueError`` naming the rate that fits and the baud that carries it."""
    b = bus_budget(rate_hz, baudrate, n_motors, return_delay_us)
    if b.fits:
        return b
    top = max_rate_hz(baudrate, n_motors, return_delay_us, dt)
    need = min_baudrate(rate_hz, n_motors, return_delay_us)
    carry = (
        f"a bus at {need} baud or faster carries {rate_hz:g} Hz (scripts/setup_motors.py switches the motors "
        "and prints the [bus] baudrate line)"
        if need is not None
        else f"no XL430 baud rate carries {rate_hz:g} Hz"
    )
    raise ValueError(
        f"rate_hz = {rate_hz:g} needs {100 * b.load:.0f} % of a {baudrate}-baud bus "
        f"({1e3 * b.cycle_s:.1f} ms "
        f"per cycle + {1e3 * b.health_s:.1f} ms health check per {HEALTH_PERIOD_S:g} s; at most "
        f"{100 * MAX_BUS_LOAD:.0f} %): set rate_hz <= {top:g} (with dt = {dt:g} s), or {carry}"
    )


__all__ = [
    "MAX_BUS_LOAD",
    "BusBudget",
    "bus_budget",
    "check_bus_budget",
    "cycle_bytes",
    "health_bytes",
    "max_rate_hz",
    "min_baudrate",
]
