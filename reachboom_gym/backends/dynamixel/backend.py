"""``DynamixelBackend``: the boom's three XL430-W250-T motors as a :class:`Backend`.

Control scheme (the paper's §5-6): the env's input is a joint acceleration u (rad/s^2, rad/s^2,
m/s^2) held for one control period ``dt``. The backend integrates it into a velocity reference and
runs an internal fixed-rate loop (``config.rate_hz``, default 50 Hz); each cycle sends one
``GroupSyncWrite`` of Goal Velocity (velocity control mode, operating mode 1) and one
``GroupSyncRead`` of Present Load/Velocity/Position. Commands are clamped to the configured speed
limits and zeroed where they would drive a joint past its position range *before* they leave, and
quantized to velocity units with error feedback (a sigma-delta quantizer) so the commanded position
does not drift by the 0.229 rpm resolution.

Safety, by structure:

* ``close()`` (context manager, ``finally``) sets Goal Velocity 0, torque off, closes the port and
  writes a ``safe_stop: close()`` log row before closing the CSV log; any exception (including
  ``KeyboardInterrupt``) inside ``reset``/``step`` first does the same safe stop, then propagates.
  The row says which motors acknowledged the torque-off: when the port is lost none can, and the
  motors are stopped by their Bus Watchdog (torque stays on, holding position).
* The Bus Watchdog is armed (``config.bus_watchdog_s``): if the host stalls, dies, or a script stops
  stepping without ``close()``, the motors stop themselves one watchdog period after the last packet.
  A tripped watchdog refuses Goal Velocity writes; ``reset`` and ``step`` notice a silence longer than
  the watchdog allows (and every health check reads the register), clear it (write 0), zero Goal
  Velocity, re-arm it and carry on from rest (``info["events"]``: ``watchdog``).
* A failed read/write is retried within the cycle; ``config.max_retries`` consecutive failures end
  in a safe stop with :class:`HardwareError` naming the motor and the failure.
* Hardware Error Status is checked on every reply's Alert bit and decoded into names; a latched
  error (overload, overheating, voltage...) is a safe stop.
* The boom's multi-turn position is lost when its motor reboots. A homed boom is marked by its LED
  (RAM, dark after every power-up or reboot): dark at start means ``homing = "refuse"`` raises and
  ``"assume_home"`` takes the boom to be at ``home_length``; dark during a run is a safe stop.
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from reachboom_gym.backends.base import Backend, FloatArray
from reachboom_gym.backends.dynamixel import budget as bus_budget
from reachboom_gym.backends.dynamixel.bus import ALERT_BIT, BusError, MotorBus
from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.dynamixel.control_table import (
    OPERATING_MODES,
    TICKS_PER_TURN,
    decode_hardware_error,
)
from reachboom_gym.backends.dynamixel.scan import scan_baud_rates
from reachboom_gym.backends.dynamixel.units import (
    RAD_PER_TICK,
    RAD_S_PER_VELOCITY_UNIT,
    load_units_to_fraction,
)

T = TypeVar("T")

STATE_REGISTERS = ("Present_Load", "Present_Velocity", "Present_Position")
#: the health check (torque, LED/homed, hardware error, watchdog: 2 sync reads) runs after a step at
#: most this often; hardware errors are also seen on every state read's Alert bit
HEALTH_PERIOD_S = bus_budget.HEALTH_PERIOD_S
#: a silence longer than this share of the Bus Watchdog period makes the next cycle check it first
STALL_SHARE = 0.8
HEALTH_REGISTERS = ("Torque_Enable", "LED", "Hardware_Error_Status")
#: ticks/s per velocity unit
_TICKS_S_PER_UNIT = RAD_S_PER_VELOCITY_UNIT / RAD_PER_TICK

LOG_COLUMNS = (
    ["t", "t_cycle", "step", "cycle"]
    + [f"u_{k}" for k in range(3)]
    + [f"v_cmd_{k}" for k in range(3)]
    + [f"goal_units_{k}" for k in range(3)]
    + [f"q_{k}" for k in range(3)]
    + [f"qd_{k}" for k in range(3)]
    + [f"load_{k}" for k in range(3)]
    + [f"ticks_{k}" for k in range(3)]
    + ["write_s", "read_s", "lateness_s", "retries", "event"]
)


class HardwareError(RuntimeError):
    """The hardware was brought to a safe stop (torque off, log flushed); the message says why."""


class DynamixelBackend(Backend):
    """The boom's XL430 motors through ``dynamixel_sdk`` (Protocol 2.0, velocity control mode).

    Args:
        config: a :class:`DynamixelConfig` or the path of its TOML file.
        dt: control period of ``step``, s; a whole number of internal cycles at ``config.rate_hz``.
        model: input model; only ``"accel"`` (the XL430 has no torque mode here).
        log_path: CSV file receiving every cycle's sample (``None``: no log).
        port: overrides ``config.port``.
        reset_speed: joint speeds used to move to a reset state, (3,) rad/s, rad/s, m/s.
        reset_tolerance: reset succeeds within this distance of the target, (3,) rad, rad, m.
        reset_timeout: longest time a reset move may take, s.
    """

    def __init__(
        self,
        config: DynamixelConfig | str | Path,
        dt: float = 0.1,
        model: str = "accel",
        log_path: str | Path | None = None,
        port: str | None = None,
        reset_speed: ArrayLike = (0.3, 0.3, 0.1),
        reset_tolerance: ArrayLike = (0.01, 0.01, 0.003),
        reset_timeout: float = 60.0,
    ) -> None:
        if model != "accel":
            raise ValueError(
                f"DynamixelBackend takes model='accel' only (joint accelerations integrated into velocity "
                f"commands): the XL430s run in velocity control mode without a torque input, got {model!r}"
            )
        cfg = config if isinstance(config, DynamixelConfig) else DynamixelConfig.from_toml(config)
        if port is not None:
            cfg = cfg.replace(port=port)
        cycles = dt * cfg.rate_hz
        if not (np.isfinite(dt) and dt > 0 and cycles >= 1 - 1e-9 and abs(cycles - round(cycles)) < 1e-6):
            raise ValueError(
                f"dt must be a positive multiple of the loop period 1/{cfg.rate_hz:g} s, got {dt!r}"
            )
        #: the loop's wire time at the configured baud (ValueError if the bus cannot carry rate_hz)
        self.budget = bus_budget.check_bus_budget(cfg.rate_hz, cfg.baudrate, dt, 3, cfg.return_delay_us)
        self.config = cfg
        self.dt = float(dt)
        self.model = "accel"
        self.cycles = int(round(cycles))
        self.period = 1.0 / cfg.rate_hz
        self.reset_speed = np.broadcast_to(np.asarray(reset_speed, float), (3,)).copy()
        self.reset_tolerance = np.broadcast_to(np.asarray(reset_tolerance, float), (3,)).copy()
        self.reset_timeout = float(reset_timeout)
        self._cals = cfg.fresh_calibrations()
        self._ids = cfg.ids
        self._vlim = cfg.velocity_limits
        self._qmin = np.array([j.position_min for j in cfg.joints])
        self._qmax = np.array([j.position_max for j in cfg.joints])
        self._unit_limit = np.array([j.velocity_limit_units() for j in cfg.joints])
        # deceleration assumed by the range guard: the profile's, less one cycle of reaction
        self._brake = np.array([0.5 * (j.accel_limit or 10.0 * j.velocity_limit) for j in cfg.joints])
        self._tick_offset = np.zeros(3)
        self._residual = np.zeros(3)
        self._v_cmd = np.zeros(3)
        self._x = np.zeros(6)
        self._ticks = np.zeros(3)
        self._loads = np.zeros(3)
        self._failures = 0
        self._step_count = 0
        self._deadline = 0.0
        self._t0 = time.perf_counter()
        self._t_cycle = self._t0
        self._closed = False
        self.last_error: str | None = None
        #: tripped Bus Watchdogs cleared and re-armed so far (in resets and steps)
        self.watchdog_recoveries = 0
        #: what the last reset did: ``events`` (e.g. ``watchdog``), ``duration_s``, ``cycles``
        self.reset_info: dict[str, Any] = {}
        self._pending_events: list[str] = []
        self._last_io = time.perf_counter()
        self._last_health = -np.inf
        self.hardware_errors: dict[str, list[str]] = {}
        self._hw_status: dict[str, list[str]] = {j.name: [] for j in cfg.joints}
        self.samples = 0
        self._log_file: IO[str] | None = None
        self._log: Any = None
        self.log_path = Path(log_path) if log_path is not None else None
        self.bus = MotorBus(cfg.port, cfg.baudrate, cfg.ids, cfg.latency_timer_ms)
        self._saved_sched: tuple[int, int] | None = None
        try:
            self._enter_realtime()
            if self.log_path is not None:
                self.log_path.parent.mkdir(parents=True, exist_ok=True)
                self._log_file = open(self.log_path, "w", newline="")  # noqa: SIM115 - closed in close()
                self._log = csv.writer(self._log_file)
                self._log.writerow(LOG_COLUMNS)
            self._open_bus()
            self._setup()
        except BaseException as e:
            self._safe_stop(f"setup failed: {e}")
            raise

    # ---- setup ---------------------------------------------------------------------------
    def _open_bus(self) -> None:
        try:
            self.bus.open()
        except BusError as e:
            raise HardwareError(
                f"{e}; check the adapter is plugged in and pass its device with --port (ls /dev/ttyUSB* "
                "/dev/serial/by-id/*), or [bus] port in the config"
            ) from None

    def _no_reply(self, dxl_id: int, name: str, err: BusError) -> HardwareError:
        """Why motor ``dxl_id`` does not answer: it answers at another baud rate, or nothing does."""
        found = scan_baud_rates(self.bus, self.config.ids, skip=self.config.baudrate)
        here = f"motor {dxl_id} ({name}) does not answer at {self.config.baudrate} baud on {self.config.port}"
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

    def _setup(self) -> None:
        cfg, bus = self.config, _RetryingBus(self.bus, self.config.max_retries)
        for j in cfg.joints:
            try:
                model = bus.ping(j.id)
            except BusError as e:
                if e.kind not in ("timeout", "corrupt"):
                    raise
                raise self._no_reply(j.id, j.name, e) from None
            if model != cfg.model_number:
                raise HardwareError(
                    f"motor {j.id} ({j.name}) has model number {model}, "
                    f"expected {cfg.model_number} (XL430-W250)"
                )
        for i in self._ids:
            bus.write("Torque_Enable", i, 0)
            bus.write("Bus_Watchdog", i, 0)
        errors = {j.name: decode_hardware_error(bus.read("Hardware_Error_Status", j.id)) for j in cfg.joints}
        errors = {k: v for k, v in errors.items() if v}
        if errors:
            raise HardwareError(f"motors report hardware errors {errors}; power-cycle or reboot them first")
        boom = cfg.joints[2]
        homed = bus.read("LED", boom.id) == 1
        if not homed and cfg.homing == "refuse":
            raise HardwareError(
                f"the boom motor (id {boom.id}) has restarted since it was homed (power-up or reboot): its "
                f"multi-turn position is unknown. Retract the boom to its home length "
                f"({cfg.home_length:g} m) "
                "and run again with --home (scripts) or homing = 'assume_home' (config)"
            )
        for j in cfg.joints:
            bus.write("Return_Delay_Time", j.id, cfg.return_delay_us // 2)
            bus.write("Operating_Mode", j.id, OPERATING_MODES["velocity"])
            bus.write("Velocity_Limit", j.id, j.velocity_limit_units())
            bus.write("Profile_Acceleration", j.id, j.profile_acceleration_units())
            bus.write("Goal_Velocity", j.id, 0)
        if not homed:
            self._home_boom()
        ticks = np.array([bus.read("Present_Position", i) for i in self._ids], dtype=float)
        self._unwrap_gimbals(ticks)
        for i in self._ids:
            bus.write("Torque_Enable", i, 1)
        if cfg.bus_watchdog_units:
            for i in self._ids:
                bus.write("Bus_Watchdog", i, cfg.bus_watchdog_units)
        self._read_state(event="setup")
        for k, cal in enumerate(self._cals):
            cal.reset_state(self._x[k])

    def _home_boom(self) -> None:
        """Take the boom to be at ``home_length``: set its Homing Offset, mark it homed (LED on)."""
        boom, bus = self.config.joints[2], _RetryingBus(self.bus, self.config.max_retries)
        bus.write("Homing_Offset", boom.id, 0)
        raw = bus.read("Present_Position", boom.id)
        target = round(self._cals[2].to_ticks(self.config.home_length))
        offset = target - raw
        if abs(offset) > 1_044_479:
            raise HardwareError(f"homing offset {offset} ticks outside the XL430's +-1044479")
        bus.write("Homing_Offset", boom.id, offset)
        bus.write("LED", boom.id, 1)

    def _unwrap_gimbals(self, ticks: np.ndarray) -> None:
        """Pick the gimbals' turn so that theta lies in (-pi, pi] (after power-up they read 0..4095)."""
        for k in range(2):
            cal = self._cals[k]
            if getattr(cal, "gear_ratio", 1.0) != 1.0:
                continue
            rel = ticks[k] - cal.zero_ticks  # type: ignore[union-attr]
            self._tick_offset[k] = -TICKS_PER_TURN * round(rel / TICKS_PER_TURN)

    # ---- measurement ---------------------------------------------------------------------
    def _decode(self, values: dict[int, dict[str, int]]) -> None:
        for k, i in enumerate(self._ids):
            v = values[i]
            ticks = v["Present_Position"] + self._tick_offset[k]
            vel_ticks = v["Present_Velocity"] * _TICKS_S_PER_UNIT
            self._ticks[k] = ticks
            self._x[k] = self._cals[k].measure(ticks)
            self._x[3 + k] = self._cals[k].slope(ticks, vel_ticks) * vel_ticks
            self._loads[k] = float(load_units_to_fraction(v["Present_Load"]))

    def _check_alerts(self, errors: dict[int, int]) -> None:
        alerted = [i for i, e in errors.items() if e & ALERT_BIT]
        if not alerted:
            return
        names = {}
        retrying = _RetryingBus(self.bus, self.config.max_retries)
        for i in alerted:
            try:
                names[i] = decode_hardware_error(retrying.read("Hardware_Error_Status", i))
            except BusError:
                names[i] = ["unreadable"]
        joints = {self.config.joints[self._ids.index(i)].name: n for i, n in names.items()}
        self.hardware_errors = joints
        raise HardwareError(f"hardware error on {joints}: the motor shut down (torque off)")

    def _read_state(self, event: str = "") -> tuple[float, int]:
        """Sync-read the state with bounded retries; returns (latency s, retries used)."""
        t0 = time.perf_counter()
        res, retries = self._retrying(lambda: self.bus.sync_read(STATE_REGISTERS), "reads")
        self._check_alerts(res.errors)
        self._decode(res.values)
        self._failures = 0
        self._last_io = time.perf_counter()
        return self._last_io - t0, retries

    def _retrying(self, op: Callable[[], T], what: str) -> tuple[T, int]:
        """``op()`` with the bounded retries of a cycle: (its result, retries used).

        A lost port ends at once; other bus errors count towards ``config.max_retries`` consecutive
        failures (the caller resets the count after a good read), then a :class:`HardwareError`.
        """
        retries = 0
        while True:
            try:
                return op(), retries
            except BusError as e:
                if e.kind == "port":
                    raise HardwareError(f"serial port lost: {e}") from None
                self._failures += 1
                retries += 1
                if self._failures > self.config.max_retries:
                    limit = self.config.max_retries
                    raise HardwareError(
                        f"{self._failures} consecutive failed {what} (max_retries={limit}); last: {e}"
                    ) from None

    def _confirm(self, name: str, dxl_id: int) -> int | None:
        """Re-read one register before acting on an alarming value of a group read.

        A late status packet of an earlier, timed-out request can pass for the reply of the next one;
        a reboot or a torque-off is declared only when a fresh single read (port cleared first, two
        tries) agrees. Returns None when neither try got a reply.
        """
        for _ in range(2):
            self.bus.recover()
            try:
                return self.bus.read(name, dxl_id)
            except BusError as e:
                if e.kind == "port":
                    raise HardwareError(f"serial port lost: {e}") from None
        return None

    def _check_health(self) -> list[str]:
        """After a step (at most every HEALTH_PERIOD_S): torque on, no latched error, boom homed, watchdog.

        A tripped Bus Watchdog (the host was silent too long; the motors stopped themselves) is
        cleared and re-armed, and the velocity integrator restarts from rest: returns ``["watchdog"]``.
        """
        try:
            res = self.bus.sync_read(HEALTH_REGISTERS)
            wd = self.bus.sync_read(("Bus_Watchdog",)) if self.config.bus_watchdog_units else None
        except BusError as e:
            if e.kind == "port":
                raise HardwareError(f"serial port lost: {e}") from None
            return []  # transient; the state reads carry their own retry budget
        self._check_alerts(res.errors)
        names = [j.name for j in self.config.joints]
        boom_id = self._ids[2]
        if res.values[boom_id]["LED"] != 1 and self._confirm("LED", boom_id) != 1:
            raise HardwareError(
                f"the boom motor (id {boom_id}) rebooted: its multi-turn position is lost; re-home the boom"
            )
        off = [
            names[k]
            for k, i in enumerate(self._ids)
            if res.values[i]["Torque_Enable"] != 1 and self._confirm("Torque_Enable", i) != 1
        ]
        if off:
            raise HardwareError(f"torque went off on {off} (motor reboot or shutdown)")
        self._hw_status = {
            names[k]: decode_hardware_error(res.values[i]["Hardware_Error_Status"])
            for k, i in enumerate(self._ids)
        }
        hw = {k: v for k, v in self._hw_status.items() if v}
        if hw:
            raise HardwareError(f"hardware error on {hw}")
        tripped = [i for i in self._ids if wd is not None and wd.values[i]["Bus_Watchdog"] == -1]
        if tripped:
            self._rearm_watchdog(tripped)
            return ["watchdog"]
        return []

    def _rearm_watchdog(self, tripped: list[int]) -> None:
        """Clear a tripped Bus Watchdog and re-arm it; the motion restarts from rest (logged).

        Per motor: Bus Watchdog 0 (clears the error; goal values writable again), Goal Velocity 0 (the
        register may still hold the command from before the trip), Profile Acceleration again (the
        stop applied it as 0), then the watchdog period.
        """
        self._log_event(
            f"watchdog_tripped on ids {tripped}: cleared and re-armed, velocity reference reset to 0"
        )
        bus = _RetryingBus(self.bus, self.config.max_retries)
        for j in self.config.joints:
            bus.write("Bus_Watchdog", j.id, 0)
            bus.write("Goal_Velocity", j.id, 0)
            bus.write("Profile_Acceleration", j.id, j.profile_acceleration_units())
            bus.write("Bus_Watchdog", j.id, self.config.bus_watchdog_units)
        self._v_cmd = np.zeros(3)
        self._residual = np.zeros(3)
        self.watchdog_recoveries += 1
        self._last_io = time.perf_counter()

    def _after_stall(self) -> list[str]:
        """The host was silent longer than the watchdog allows: check and re-arm before commanding."""
        try:
            wd = self.bus.sync_read(("Bus_Watchdog",))
        except BusError as e:
            if e.kind == "port":
                raise HardwareError(f"serial port lost: {e}") from None
            return []
        tripped = [i for i in self._ids if wd.values[i]["Bus_Watchdog"] == -1]
        if tripped:
            self._rearm_watchdog(tripped)
            return ["watchdog"]
        self._last_io = time.perf_counter()
        return []

    def _stalled(self) -> bool:
        """Whether the bus has been silent long enough that the motors' watchdog may have tripped."""
        wd_s = self.config.bus_watchdog_s
        return bool(wd_s) and time.perf_counter() - self._last_io > STALL_SHARE * wd_s

    # ---- commands ------------------------------------------------------------------------
    def _to_units(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint speeds (3,) -> (Goal Velocity register integers, the joint speeds they stand for).

        Limits are applied first (speed limits, braking distance to the range ends), then the speeds
        are rounded to register units with error feedback (sigma-delta).
        """
        v = np.clip(v, -self._vlim, self._vlim)
        q = self._x[:3]
        # never faster than what the profile deceleration can stop before the range ends
        v_hi = np.sqrt(2.0 * self._brake * np.maximum(self._qmax - q, 0.0))
        v_lo = np.sqrt(2.0 * self._brake * np.maximum(q - self._qmin, 0.0))
        v = np.clip(v, -v_lo, v_hi)
        units = np.zeros(3)
        for k in range(3):
            slope = self._cals[k].slope(self._ticks[k], v[k])
            units[k] = v[k] / slope / _TICKS_S_PER_UNIT
        want = units + self._residual
        n = np.clip(np.rint(want), -self._unit_limit, self._unit_limit)
        self._residual = np.where(np.abs(n) >= self._unit_limit, 0.0, want - n)
        self._residual = np.where(v == 0.0, 0.0, self._residual)
        return n.astype(np.int64), v

    def _cycle(self, v: np.ndarray, u: np.ndarray, cycle: int, event: str = "") -> dict[str, float]:
        """One loop cycle in its slot of the fixed schedule: sync write, sync read, log.

        Slot k starts at t0 + k * period (deadlines advance by exactly one period: no drift). A cycle
        that starts late by up to ``config.max_lag_s`` keeps the schedule, so the next cycles start at
        once until it is caught up and the loop keeps its rate through a short stall; a longer lag
        restarts the schedule from now.
        """
        now = _wait_until(self._deadline)
        lateness = now - self._deadline
        overrun = lateness > self.period
        restart = lateness > max(self.config.max_lag_s, self.period)
        if restart:  # the caller (or the bus) was away too long: restart the schedule from now
            self._deadline = now
        self._deadline += self.period
        self._t_cycle = now
        units, v = self._to_units(v)
        goal = dict(zip(self._ids, units.tolist(), strict=True))
        w, retries = self._retrying(lambda: self.bus.sync_write("Goal_Velocity", goal), "writes")
        r, rr = self._read_state()
        retries += rr
        self._log_row(cycle, u, v, units, w, r, lateness, retries, event)
        return {
            "write_s": w,
            "read_s": r,
            "lateness_s": lateness,
            "retries": retries,
            "start": now,
            "overrun": overrun,
            "restart": restart,
        }

    def _log_row(
        self,
        cycle: int,
        u: np.ndarray,
        v: np.ndarray,
        units: np.ndarray,
        w: float,
        r: float,
        lateness: float,
        retries: int,
        event: str,
    ) -> None:
        self.samples += 1
        if self._log is None:
            return
        t = time.perf_counter() - self._t0
        self._log.writerow(
            [
                f"{t:.6f}",
                f"{self._t_cycle - self._t0:.6f}",
                self._step_count,
                cycle,
                *(f"{a:.6g}" for a in u),
                *(f"{a:.6g}" for a in v),
                *units.tolist(),
                *(f"{a:.7g}" for a in self._x),
                *(f"{a:.4f}" for a in self._loads),
                *(f"{a:.0f}" for a in self._ticks),
                f"{w:.6f}",
                f"{r:.6f}",
                f"{lateness:.6f}",
                retries,
                event,
            ]
        )

    # ---- Backend API ---------------------------------------------------------------------
    def reset(self, x0: FloatArray) -> FloatArray:
        """Move the boom to joint state ``x0`` (6,) (velocities must be 0) and return the measured state.

        Raises:
            ValueError: x0 has the wrong shape, is not finite, has nonzero velocity or lies outside
                the configured joint ranges (nothing moves).
            HardwareError: the move failed or timed out (after a safe stop).
        """
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (6,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite (6,) state [q (rad, rad, m), qd], got shape {x0.shape}")
        if np.any(np.abs(x0[3:]) > 1e-9):
            raise ValueError(f"the hardware resets to rest: x0 velocities must be 0, got {x0[3:]}")
        q0 = x0[:3]
        if np.any(q0 < self._qmin) or np.any(q0 > self._qmax):
            raise ValueError(f"x0 joints {q0} outside the configured ranges [{self._qmin}, {self._qmax}]")
        self._require_open()
        try:
            self._move_to(q0)
        except BaseException as e:
            self._safe_stop(f"reset failed: {e}")
            raise
        return self._x.copy()

    def _move_to(self, q0: np.ndarray) -> None:
        """Drive to joint positions ``q0`` (3,) at ``reset_speed``, recovering a tripped watchdog.

        A pause since the last command longer than the Bus Watchdog period (between trials, say) has
        tripped the motors' watchdog: it is cleared and re-armed before the first command, and the
        health check (watchdog included) runs every ``HEALTH_PERIOD_S`` during the move.
        """
        t_start = time.perf_counter()
        events: list[str] = []
        self._deadline = t_start
        if self._stalled():
            events += self._after_stall()
        self._read_state()
        t_end = time.perf_counter() + self.reset_timeout
        settled = 0
        cycles = 0
        gain = 1.5
        while True:
            err = q0 - self._x[:3]
            if np.all(np.abs(err) <= self.reset_tolerance) and np.all(
                np.abs(self._x[3:]) <= 2 * self._vlim * 0.05
            ):
                settled += 1
                if settled >= 3:
                    break
            else:
                settled = 0
            if time.perf_counter() > t_end:
                raise HardwareError(
                    f"reset did not reach {q0} within {self.reset_timeout} s (at {self._x[:3]})"
                )
            if self._stalled():
                events += self._after_stall()
            if time.perf_counter() - self._last_health >= HEALTH_PERIOD_S:
                self._last_health = time.perf_counter()
                events += self._check_health()
            v = np.clip(gain * err, -self.reset_speed, self.reset_speed)
            self._cycle(v, np.zeros(3), -1, "reset")
            cycles += 1
        self._cycle(np.zeros(3), np.zeros(3), -1, "reset_done")
        self._v_cmd = np.zeros(3)
        self._residual = np.zeros(3)
        self._flush()
        self.reset_info = {
            "events": events,
            "duration_s": time.perf_counter() - t_start,
            "cycles": cycles + 1,
            "watchdog_recoveries": self.watchdog_recoveries,
        }
        self._pending_events = [f"reset:{e}" for e in events]

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        """Apply joint accelerations ``u`` (3,) [rad/s^2, rad/s^2, m/s^2] for ``dt``; measure.

        Returns:
            The measured state (6,) after the last cycle and ``info`` with ``timing`` (period jitter,
            read/write latency, lateness, s; ``overruns``: cycles that started more than a period late;
            ``restarts``: cycles later than ``config.max_lag_s``, after which the schedule restarted),
            ``loads`` (3,) (fraction of stall torque),
            ``commanded_velocity`` (3,), ``retries``, ``events`` (e.g. ``watchdog``: a tripped Bus
            Watchdog was cleared and the motion restarted from rest; ``reset:watchdog``: the reset
            before this step did so), ``watchdog_recoveries`` (so far), ``samples``.

        Raises:
            ValueError: u is not a finite (3,) array (nothing is sent).
            HardwareError: a fault ended in a safe stop (torque off, log flushed).
        """
        u = np.asarray(u, dtype=float)
        if u.shape != (3,) or not np.all(np.isfinite(u)):
            raise ValueError(
                f"u must be a finite (3,) joint acceleration [rad/s^2, rad/s^2, m/s^2], got {u!r}"
            )
        self._require_open()
        try:
            return self._step(u)
        except BaseException as e:
            self._safe_stop(f"step failed: {type(e).__name__}: {e}")
            raise

    def _step(self, u: np.ndarray) -> tuple[FloatArray, dict[str, Any]]:
        self._step_count += 1
        events, self._pending_events = self._pending_events, []
        v0 = self._x[3:].copy() if self.config.integrate_from == "measured" else self._v_cmd.copy()
        stats = []
        c0 = 0  # the cycle the integration starts from (after a watchdog recovery: from rest, there)
        for c in range(self.cycles):
            if self._stalled():  # the caller (or a stall) left the bus silent: the watchdog may have tripped
                tripped = self._after_stall()
                if tripped:
                    events += [e for e in tripped if e not in events]
                    v0, c0 = np.zeros(3), c
            v = v0 + u * (c - c0 + 0.5) * self.period
            stats.append(self._cycle(v, u, c))
        self._v_cmd = v0 + u * (self.cycles - c0) * self.period
        if self.config.integrate_from != "reference":
            self._v_cmd = np.clip(self._v_cmd, -self._vlim, self._vlim)
        now = time.perf_counter()
        if now - self._last_health >= HEALTH_PERIOD_S - 0.5 * self.period:
            self._last_health = now
            events += [e for e in self._check_health() if e not in events]
        self._flush()
        starts = np.array([s["start"] for s in stats])
        periods = np.diff(starts) if starts.size > 1 else np.zeros(0)
        jitter = float(np.max(np.abs(periods - self.period))) if periods.size else 0.0
        info = {
            "timing": {
                "period_jitter_max_s": jitter,
                "lateness_max_s": max(s["lateness_s"] for s in stats),
                "read_latency_max_s": max(s["read_s"] for s in stats),
                "read_latency_mean_s": float(np.mean([s["read_s"] for s in stats])),
                "write_latency_max_s": max(s["write_s"] for s in stats),
                "cycles": self.cycles,
                "overruns": int(sum(s["overrun"] for s in stats)),
                "restarts": int(sum(s["restart"] for s in stats)),
            },
            "loads": self._loads.copy(),
            "commanded_velocity": np.clip(self._v_cmd, -self._vlim, self._vlim),
            "reference_velocity": self._v_cmd.copy(),
            "retries": int(sum(s["retries"] for s in stats)),
            "hardware_error": dict(self._hw_status),
            "events": events,
            "watchdog_recoveries": self.watchdog_recoveries,
            "samples": self.samples,
        }
        return self._x.copy(), info

    # ---- shutdown ------------------------------------------------------------------------
    def _require_open(self) -> None:
        if self._closed:
            raise HardwareError(f"the backend is closed ({self.last_error or 'close() was called'})")

    def _flush(self) -> None:
        if self._log_file is not None:
            self._log_file.flush()

    def _log_event(self, text: str) -> None:
        if self._log is not None:
            t = time.perf_counter() - self._t0
            blank = [""] * (len(LOG_COLUMNS) - 5)
            self._log.writerow([f"{t:.6f}", "", self._step_count, -1, *blank, text])

    def _safe_stop(self, reason: str) -> None:
        """Best-effort: stop, torque off, close port, log it, close the log. Never raises."""
        if self._closed:
            return
        self.last_error = reason
        self._shutdown(reason)

    def _enter_realtime(self) -> None:
        """Run this process at ``config.realtime_priority`` (SCHED_FIFO) while the backend is open."""
        prio = self.config.realtime_priority
        if prio == 0:
            return
        saved = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        except PermissionError:
            raise HardwareError(
                f"realtime_priority {prio} needs root or CAP_SYS_NICE; set it to 0 to run without"
            ) from None
        self._saved_sched = saved

    def _leave_realtime(self) -> None:
        if self._saved_sched is not None:
            policy, prio = self._saved_sched
            try:
                os.sched_setscheduler(0, policy, os.sched_param(prio))
            except OSError:
                pass
            self._saved_sched = None

    def _stop_motors(self) -> list[int]:
        """Goal Velocity 0 and torque off on every motor (5 tries each); the IDs that acknowledged both."""
        done = []
        for i in self._ids:
            acked = 0
            for name, value in (("Goal_Velocity", 0), ("Torque_Enable", 0)):
                for attempt in range(5):
                    self.bus.recover()
                    try:
                        self.bus.write(name, i, value)
                        acked += 1
                        break
                    except BusError as e:
                        if e.kind == "port":
                            break
                        time.sleep(0.002 * (attempt + 1))  # let a late reply drain
                    except Exception:  # noqa: BLE001
                        break
            if acked == 2:
                done.append(i)
        return done

    def _shutdown(self, reason: str) -> None:
        """Stop the motors, close the port, write the ``safe_stop`` log row, close the log."""
        done: list[int] = []
        if self.bus.is_open:
            done = self._stop_motors()
            self.bus.close()
        missing = [i for i in self._ids if i not in done]
        if not missing:
            outcome = f"Goal Velocity 0 and torque off on ids {done}"
        else:
            outcome = (
                f"torque-off not acknowledged by ids {missing} (port lost?): their Bus Watchdog "
                f"({self.config.bus_watchdog_s:g} s) stops them, torque stays on"
            )
        try:
            self._log_event(f"safe_stop: {reason}; {outcome}")
        except Exception:  # noqa: BLE001
            pass
        if self._log_file is not None:
            try:
                self._log_file.flush()
                self._log_file.close()
            except Exception:  # noqa: BLE001
                pass
            self._log_file = None
            self._log = None
        self._leave_realtime()
        self._closed = True

    def close(self) -> None:
        """Goal velocity 0, torque off, port closed, a ``safe_stop: close()`` log row, log closed.

        Idempotent."""
        if not self._closed:
            self._shutdown("close()")

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    @property
    def closed(self) -> bool:
        """Whether the backend has been closed (normally or by a safe stop)."""
        return self._closed


class _RetryingBus:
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


#: the deadline wait sleeps until this close to the deadline, then spins (sleep overshoots ~0.1 ms)
SPIN_MARGIN_S = 5e-4


def _wait_until(t: float) -> float:
    """Sleep, then spin the last ``SPIN_MARGIN_S``, until ``time.perf_counter() >= t``; return the time."""
    while True:
        now = time.perf_counter()
        left = t - now
        if left <= 0:
            return now
        if left > SPIN_MARGIN_S:
            time.sleep(left - SPIN_MARGIN_S)


__all__ = ["LOG_COLUMNS", "DynamixelBackend", "HardwareError"]
