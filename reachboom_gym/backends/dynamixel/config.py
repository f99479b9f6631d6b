"""Hardware configuration: a frozen :class:`DynamixelConfig`, loaded from TOML and validated.

The file the user edits (see ``xl430_prototype.toml`` next to this module)::

    [bus]      port, baudrate, latency_timer_ms, max_retries, bus_watchdog_ms, return_delay_us
    [loop]     rate_hz, integrate_from ("command" | "reference" | "measured"), max_lag_ms,
               realtime_priority
    [joints.theta1] / [joints.theta2]   id, direction, zero_ticks, gear_ratio,
                                        velocity_limit (rad/s), accel_limit (rad/s^2),
                                        position_min, position_max (rad)
    [joints.d3]  id, calibration ("linear" | "lookup" | "hysteresis"), direction,
                 linear: ref_ticks, ref_length (m), length_per_tick (m) or length_per_turn (m)
                 lookup: table (CSV), length_unit (m per unit); hysteresis: extend_table, retract_table
                 velocity_limit (m/s), accel_limit (m/s^2), position_min, position_max (m),
                 homing ("refuse" | "assume_home"), home_length (m)

Unknown keys raise ``ValueError`` naming them; so do out-of-range values.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from reachboom_gym.backends.dynamixel.calibration import (
    HysteresisBoomCalibration,
    JointCalibration,
    LinearBoomCalibration,
    LookupBoomCalibration,
    RevoluteCalibration,
)
from reachboom_gym.backends.dynamixel.control_table import (
    BAUD_RATES,
    BUS_WATCHDOG_UNIT_S,
    PROFILE_ACCEL_MAX,
    VELOCITY_LIMIT_MAX,
    XL430_W250_MODEL_NUMBER,
)
from reachboom_gym.backends.dynamixel.units import (
    RAD_PER_TICK,
    RAD_S2_PER_ACCEL_UNIT,
    RAD_S_PER_VELOCITY_UNIT,
)

JOINT_NAMES = ("theta1", "theta2", "d3")
#: XL430-W250-T stall torque at 12 V, N*m (e-Manual).
XL430_STALL_TORQUE = 1.5
HOMING_MODES = ("refuse", "assume_home")
INTEGRATE_FROM = ("command", "reference", "measured")


def prototype_config_path() -> Path:
    """Path of the shipped example config (the ReachBot boom prototype)."""
    return Path(str(resources.files("reachboom_gym.backends.dynamixel") / "xl430_prototype.toml"))


@dataclass(frozen=True)
class JointConfig:
    """One motor and the joint it drives.

    Attributes:
        name: ``theta1``, ``theta2`` or ``d3``.
        id: Dynamixel ID on the bus (0..252).
        calibration: ticks <-> joint map (see :mod:`calibration`).
        velocity_limit: commanded joint speeds are clamped to +-this (rad/s or m/s).
        accel_limit: Profile Acceleration written to the motor, joint units/s^2 (0: no profile).
        position_min, position_max: joint range (rad or m); commands driving beyond it are zeroed.
        stall_torque: motor stall torque for Present Load conversion, N*m.
    """

    name: str
    id: int
    calibration: JointCalibration
    velocity_limit: float
    accel_limit: float
    position_min: float
    position_max: float
    stall_torque: float = XL430_STALL_TORQUE

    def max_ticks_per_s(self) -> float:
        """Shaft speed (ticks/s) needed for ``velocity_limit`` where the calibration is steepest."""
        cal = self.calibration
        if isinstance(cal, LookupBoomCalibration):
            slopes = np.diff(cal.lengths) / np.diff(cal.ticks)
            return self.velocity_limit / float(np.min(slopes))
        if isinstance(cal, HysteresisBoomCalibration):
            s = [np.min(np.diff(c.lengths) / np.diff(c.ticks)) for c in (cal.extend, cal.retract)]
            return self.velocity_limit / float(min(s))
        return self.velocity_limit / abs(cal.slope(0.0))

    def velocity_limit_units(self) -> int:
        """Velocity Limit (44) register value covering ``velocity_limit`` (rounded up)."""
        units = self.max_ticks_per_s() * RAD_PER_TICK / RAD_S_PER_VELOCITY_UNIT
        return int(np.ceil(units - 1e-9))

    def profile_acceleration_units(self) -> int:
        """Profile Acceleration (108) register value for ``accel_limit`` (0 = none; at least 1)."""
        if self.accel_limit == 0:
            return 0
        ticks_s2 = self.max_ticks_per_s() / self.velocity_limit * self.accel_limit
        units = ticks_s2 * RAD_PER_TICK / RAD_S2_PER_ACCEL_UNIT
        return int(min(PROFILE_ACCEL_MAX, max(1, np.ceil(units))))


@dataclass(frozen=True)
class DynamixelConfig:
    """Everything the Dynamixel backend needs. Frozen; load with :meth:`from_toml`.

    Attributes:
        port: serial device (``/dev/ttyUSB0``; the emulator prints its pty path).
        baudrate: bus speed, bit/s (must match the motors' Baud Rate register).
        joints: the three joints in order theta1, theta2, d3.
        rate_hz: internal control-loop rate (one sync write + one sync read per cycle), Hz.
        latency_timer_ms: USB-serial latency the SDK adds to its reply timeout (FTDI default 16).
        max_retries: consecutive failed cycles tolerated before a safe stop.
        bus_watchdog_s: motors stop if no packet arrives for this long (0.02 s units, 0 = off).
        return_delay_us: Return Delay Time written to the motors, us (even, 0..508).
        integrate_from: where each step's velocity integration starts: ``command`` (the last command,
            held inside the speed limits: anti-windup, for closed loops), ``reference`` (the unclamped
            integral of every input so far: an open-loop plan's own velocity profile; only the
            outgoing commands are clamped, as when the paper played its plans) or ``measured``.
        max_lag_s: the loop keeps a fixed schedule (cycle k starts at t0 + k / rate_hz, no drift). A
            cycle late by up to this much is followed by the next ones at once until the schedule is
            caught up, so the loop keeps its rate (and every sample) through short stalls; a longer
            lag restarts the schedule from now (counted in ``info["timing"]["restarts"]``).
        realtime_priority: 0 (off) or the SCHED_FIFO priority (1..99) the process runs at while the
            backend is open (restored on close), as control loops on Linux do: the loop then no longer
            waits behind other processes for the CPU. Needs root or CAP_SYS_NICE.
        homing: what to do when the boom's multi-turn position is unknown (``refuse``/``assume_home``).
        home_length: boom length assumed by ``assume_home``, m.
        model_number: expected Model Number (1060: XL430-W250).
        protocol: Dynamixel protocol version (2.0 only).
    """

    port: str = "/dev/ttyUSB0"
    baudrate: int = 57600
    joints: tuple[JointConfig, ...] = field(default_factory=tuple)
    rate_hz: float = 50.0
    latency_timer_ms: float = 16.0
    max_retries: int = 3
    bus_watchdog_s: float = 0.1
    return_delay_us: int = 0
    integrate_from: str = "command"
    max_lag_s: float = 0.1
    realtime_priority: int = 0
    homing: str = "refuse"
    home_length: float = 0.2
    model_number: int = XL430_W250_MODEL_NUMBER
    protocol: float = 2.0

    def __post_init__(self) -> None:
        if self.baudrate not in BAUD_RATES.values():
            raise ValueError(
                f"baudrate {self.baudrate!r} not supported; accepted: {sorted(BAUD_RATES.values())}"
            )
        if tuple(j.name for j in self.joints) != JOINT_NAMES:
            raise ValueError(
                f"joints must be {JOINT_NAMES} in that order, got {[j.name for j in self.joints]}"
            )
        ids = [j.id for j in self.joints]
        if len(set(ids)) != 3 or any(not 0 <= i <= 252 for i in ids):
            raise ValueError(f"motor ids must be 3 distinct integers in 0..252, got {ids}")
        for j in self.joints:
            _check_joint(j)
        self._check_loop()
        if not (0.0 <= self.latency_timer_ms <= 100.0):
            raise ValueError(f"latency_timer_ms must be in [0, 100], got {self.latency_timer_ms!r}")
        if int(self.max_retries) != self.max_retries or not 0 <= self.max_retries <= 100:
            raise ValueError(f"max_retries must be an integer in [0, 100], got {self.max_retries!r}")
        wd = self.bus_watchdog_s / BUS_WATCHDOG_UNIT_S
        if self.bus_watchdog_s != 0 and not (1 <= round(wd) <= 127 and abs(wd - round(wd)) < 1e-6):
            raise ValueError(
                "bus_watchdog_s must be 0 (off) or a multiple of 0.02 s in [0.02, 2.54], "
                f"got {self.bus_watchdog_s!r}"
            )
        if self.bus_watchdog_s != 0 and self.bus_watchdog_s < 2.0 / self.rate_hz:
            raise ValueError(
                f"bus_watchdog_s {self.bus_watchdog_s} must be >= 2 control periods "
                f"({2.0 / self.rate_hz:.3g} s)"
            )
        if not (0 <= self.return_delay_us <= 508 and self.return_delay_us % 2 == 0):
            raise ValueError(f"return_delay_us must be even in [0, 508], got {self.return_delay_us!r}")
        if self.integrate_from not in INTEGRATE_FROM:
            raise ValueError(f"integrate_from must be one of {INTEGRATE_FROM}, got {self.integrate_from!r}")
        if self.homing not in HOMING_MODES:
            raise ValueError(f"homing must be one of {HOMING_MODES}, got {self.homing!r}")
        if self.protocol != 2.0:
            raise ValueError(f"only Dynamixel Protocol 2.0 is supported, got {self.protocol!r}")

    def _check_loop(self) -> None:
        if not (np.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 1000.0):
            raise ValueError(f"rate_hz must be in [1, 1000] Hz, got {self.rate_hz!r}")
        if not (np.isfinite(self.max_lag_s) and 0.0 <= self.max_lag_s <= 1.0):
            raise ValueError(f"max_lag_s must be in [0, 1] s, got {self.max_lag_s!r}")
        prio = self.realtime_priority
        if int(prio) != prio or not 0 <= prio <= 99:
            raise ValueError(f"realtime_priority must be an integer in [0, 99] (0 = off), got {prio!r}")

    @property
    def ids(self) -> tuple[int, ...]:
        """Motor IDs in joint order."""
        return tuple(j.id for j in self.joints)

    @property
    def bus_watchdog_units(self) -> int:
        """Bus Watchdog (98) register value (20 ms units)."""
        return int(round(self.bus_watchdog_s / BUS_WATCHDOG_UNIT_S))

    @property
    def velocity_limits(self) -> np.ndarray:
        """Joint speed limits (3,): rad/s, rad/s, m/s."""
        return np.array([j.velocity_limit for j in self.joints])

    def replace(self, **changes: Any) -> DynamixelConfig:
        """A validated copy with fields changed."""
        return replace(self, **changes)

    def fresh_calibrations(self) -> list[JointCalibration]:
        """Private copies of the joint calibrations (stateful ones must not be shared)."""
        return [copy.deepcopy(j.calibration) for j in self.joints]

    @classmethod
    def from_toml(cls, path: str | Path, **overrides: Any) -> DynamixelConfig:
        """Load and validate a TOML config; ``overrides`` replace top-level fields (e.g. ``port``)."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ValueError(f"config file {str(path)!r} not found") from None
        except (IsADirectoryError, PermissionError, UnicodeDecodeError) as e:
            raise ValueError(f"config file {str(path)!r} cannot be read: {e}") from None
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{path}: invalid TOML: {e}") from None
        try:
            return cls.from_dict(data, base_dir=path.parent, **overrides)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None

    @classmethod
    def prototype(cls, **overrides: Any) -> DynamixelConfig:
        """The shipped prototype config (``xl430_prototype.toml``)."""
        return cls.from_toml(prototype_config_path(), **overrides)

    @classmethod
    def from_dict(
        cls, data: dict[str, Any], base_dir: Path | None = None, **overrides: Any
    ) -> DynamixelConfig:
        """Build from the parsed TOML structure (see the module docstring)."""
        data = copy.deepcopy(data)
        _no_unknown(data, {"bus", "loop", "joints"}, "top level")
        bus = data.get("bus", {})
        loop = data.get("loop", {})
        _no_unknown(
            bus,
            {
                "port",
                "baudrate",
                "latency_timer_ms",
                "max_retries",
                "bus_watchdog_ms",
                "return_delay_us",
                "model_number",
                "protocol",
            },
            "[bus]",
        )
        _no_unknown(loop, {"rate_hz", "integrate_from", "max_lag_ms", "realtime_priority"}, "[loop]")
        joints_d = data.get("joints", {})
        _no_unknown(joints_d, set(JOINT_NAMES), "[joints]")
        missing = [n for n in JOINT_NAMES if n not in joints_d]
        if missing:
            raise ValueError(f"[joints] is missing {missing}")
        for n in JOINT_NAMES:
            _no_unknown(joints_d[n], set(joints_d[n]), f"[joints.{n}]")  # each must be a table
        boom = joints_d["d3"]
        kwargs: dict[str, Any] = {
            "port": _get(bus, "port", str, "/dev/ttyUSB0", "[bus]"),
            "baudrate": _get(bus, "baudrate", int, 57600, "[bus]"),
            "latency_timer_ms": _get(bus, "latency_timer_ms", float, 16.0, "[bus]"),
            "max_retries": _get(bus, "max_retries", int, 3, "[bus]"),
            "bus_watchdog_s": _get(bus, "bus_watchdog_ms", float, 100.0, "[bus]") / 1000.0,
            "return_delay_us": _get(bus, "return_delay_us", int, 0, "[bus]"),
            "model_number": _get(bus, "model_number", int, XL430_W250_MODEL_NUMBER, "[bus]"),
            "protocol": _get(bus, "protocol", float, 2.0, "[bus]"),
            "rate_hz": _get(loop, "rate_hz", float, 50.0, "[loop]"),
            "integrate_from": _get(loop, "integrate_from", str, "command", "[loop]"),
            "max_lag_s": _get(loop, "max_lag_ms", float, 100.0, "[loop]") / 1000.0,
            "realtime_priority": _get(loop, "realtime_priority", int, 0, "[loop]"),
            "homing": _get(boom, "homing", str, "refuse", "[joints.d3]"),
            "home_length": _get(boom, "home_length", float, 0.2, "[joints.d3]"),
            "joints": (),
        }
        boom.pop("homing", None)
        boom.pop("home_length", None)
        kwargs["joints"] = tuple(_joint_from_dict(n, joints_d[n], base_dir) for n in JOINT_NAMES)
        unknown = set(overrides) - set(kwargs)
        if unknown:
            raise ValueError(f"unknown config overrides {sorted(unknown)}; accepted: {sorted(kwargs)}")
        kwargs.update(overrides)
        return cls(**kwargs)


_COMMON_KEYS = {
    "id",
    "direction",
    "velocity_limit",
    "accel_limit",
    "position_min",
    "position_max",
    "stall_torque",
}


_TYPE_NAMES = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


def _get(table: dict[str, Any], key: str, kind: type, default: Any, where: str) -> Any:
    """``table[key]`` (or ``default``) as ``kind``; ``ValueError`` naming the key and the type expected.

    Integers are accepted for floats; floats with a fractional part and booleans are not integers.
    """
    if key not in table:
        return default
    v = table[key]
    ok = (
        (kind is int and isinstance(v, int) and not isinstance(v, bool))
        or (kind is float and isinstance(v, (int, float)) and not isinstance(v, bool))
        or (kind is str and isinstance(v, str))
        or (kind is bool and isinstance(v, bool))
    )
    if kind is int and isinstance(v, float) and v.is_integer():
        v, ok = int(v), True
    if not ok:
        raise ValueError(f"{where} {key} must be {_TYPE_NAMES[kind]}, got {v!r}")
    return kind(v)


def _no_unknown(d: Any, allowed: set[str], where: str) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"{where} must be a table, got {d!r}")
    unknown = set(d) - allowed
    if unknown:
        raise ValueError(f"unknown keys {sorted(unknown)} in {where}; accepted: {sorted(allowed)}")


def _resolve(p: str, base_dir: Path | None) -> Path:
    path = Path(p)
    if not path.is_absolute() and base_dir is not None and (base_dir / path).exists():
        return base_dir / path
    return path


def _boom_calibration(d: dict[str, Any], base_dir: Path | None) -> JointCalibration:
    w = "[joints.d3]"
    kind = _get(d, "calibration", str, "linear", w)
    direction = _get(d, "direction", int, 1, w)
    d.pop("calibration", None)
    d.pop("direction", None)
    if kind == "linear":
        _no_unknown(
            d, _COMMON_KEYS | {"ref_ticks", "ref_length", "length_per_tick", "length_per_turn"}, "[joints.d3]"
        )
        if "length_per_tick" in d and "length_per_turn" in d:
            raise ValueError("[joints.d3]: give length_per_tick or length_per_turn, not both")
        lpt = (
            _get(d, "length_per_tick", float, 0.0, w)
            or _get(d, "length_per_turn", float, 4.12e-5 * 4096, w) / 4096
        )
        return LinearBoomCalibration(
            _get(d, "ref_ticks", float, 300.0, w), _get(d, "ref_length", float, 0.2, w), lpt, direction
        )
    if direction != 1:
        raise ValueError("[joints.d3]: table calibrations take ticks increasing with length (direction = 1)")
    unit = _get(d, "length_unit", float, 0.01, w)
    d.pop("length_unit", None)
    if kind == "lookup":
        _no_unknown(d, _COMMON_KEYS | {"table", "extrapolate"}, "[joints.d3]")
        return LookupBoomCalibration.from_csv(
            _resolve(_get(d, "table", str, "extending.csv", w), base_dir),
            unit,
            _get(d, "extrapolate", bool, True, w),
        )
    if kind == "hysteresis":
        _no_unknown(d, _COMMON_KEYS | {"extend_table", "retract_table"}, "[joints.d3]")
        return HysteresisBoomCalibration.from_csv(
            _resolve(_get(d, "extend_table", str, "extending.csv", w), base_dir),
            _resolve(_get(d, "retract_table", str, "retracting.csv", w), base_dir),
            unit,
        )
    raise ValueError(
        f"[joints.d3] calibration {kind!r} unknown; accepted: ['linear', 'lookup', 'hysteresis']"
    )


def _joint_from_dict(name: str, d: dict[str, Any], base_dir: Path | None) -> JointConfig:
    d = dict(d)
    w = f"[joints.{name}]"
    if "id" not in d:
        raise ValueError(f"{w} needs an id")
    common = {k: d[k] for k in _COMMON_KEYS if k in d}
    if name == "d3":
        cal = _boom_calibration(d, base_dir)
        defaults = (0.17, 0.5, 0.05, 2.0)
    else:
        _no_unknown(d, _COMMON_KEYS | {"zero_ticks", "gear_ratio"}, w)
        if "zero_ticks" not in d:
            raise ValueError(f"{w} needs zero_ticks")
        cal = RevoluteCalibration(
            _get(d, "zero_ticks", float, 0.0, w),
            _get(d, "direction", int, 1, w),
            _get(d, "gear_ratio", float, 1.0, w),
        )
        defaults = (1.0, 0.25, -np.pi, np.pi)
    return JointConfig(
        name=name,
        id=_get(common, "id", int, 0, w),
        calibration=cal,
        velocity_limit=_get(common, "velocity_limit", float, defaults[0], w),
        accel_limit=_get(common, "accel_limit", float, defaults[1], w),
        position_min=_get(common, "position_min", float, defaults[2], w),
        position_max=_get(common, "position_max", float, defaults[3], w),
        stall_torque=_get(common, "stall_torque", float, XL430_STALL_TORQUE, w),
    )


def _check_joint(j: JointConfig) -> None:
    for k in ("velocity_limit", "stall_torque"):
        v = getattr(j, k)
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"joint {j.name}: {k} must be > 0, got {v!r}")
    if not (np.isfinite(j.accel_limit) and j.accel_limit >= 0):
        raise ValueError(f"joint {j.name}: accel_limit must be >= 0 (0 = no profile), got {j.accel_limit!r}")
    if not (np.isfinite(j.position_min) and np.isfinite(j.position_max) and j.position_min < j.position_max):
        raise ValueError(
            f"joint {j.name}: need position_min < position_max, got {j.position_min}, {j.position_max}"
        )
    units = j.velocity_limit_units()
    if units > VELOCITY_LIMIT_MAX:
        raise ValueError(
            f"joint {j.name}: velocity_limit {j.velocity_limit} needs {units} velocity units, "
            f"above the XL430's {VELOCITY_LIMIT_MAX}"
        )
