"""``DynamixelBackend``: the boom's three XL430-W250-T motors as a :class:`Backend`.

Control scheme (the paper's §5-6): the env's input is a joint acceleration u (rad/s^2, rad/s^2,
m/s^2) held for one control period ``dt``. The backend integrates it into a velocity reference and
runs an internal fixed-rate loop (``config.rate_hz``, default 50 Hz); each cycle sends one
``GroupSyncWrite`` of Goal Velocity (velocity control mode, operating mode 1) and one
``GroupSyncRead`` of Present Load/Velocity/Position. Commands are clamped to the configured speed
limits and zeroed where they would drive a joint past its position range *before* they leave, and
quantized to velocity units with error feedback (a sigma-delta quantizer) so the commanded position
does not drift by the 0.229 rpm resolution.

Safety, by structure (each case and its log row: this package's README.md, docs/hardware.md):
``close()`` (context manager, ``finally``) and any exception in ``reset``/``step`` end in the safe stop
of :func:`faults.stop_motors` (Goal Velocity 0, torque off, port closed, a ``safe_stop`` log row); the
armed Bus Watchdog stops the motors when the host goes silent, and a tripped one is cleared and re-armed
(``info["events"]``: ``watchdog``); failed reads/writes are retried up to ``config.max_retries`` in a
row; Hardware Error Status (every reply's Alert bit), a torque-off and a rebooted boom (its LED marks it
homed) are safe stops (:mod:`faults`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from reachboom_gym.backends.base import Backend, FloatArray
from reachboom_gym.backends.dynamixel import budget as bus_budget
from reachboom_gym.backends.dynamixel import faults
from reachboom_gym.backends.dynamixel.bringup import bring_up, open_port
from reachboom_gym.backends.dynamixel.bus import BusError, MotorBus
from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.dynamixel.cycle_log import LOG_COLUMNS, CycleLog
from reachboom_gym.backends.dynamixel.faults import HardwareError
from reachboom_gym.backends.dynamixel.realtime import enter_realtime, leave_realtime, wait_until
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
#: ticks/s per velocity unit
_TICKS_S_PER_UNIT = RAD_S_PER_VELOCITY_UNIT / RAD_PER_TICK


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
        self._hw_status: dict[str, list[str]] = {j.name: [] for j in cfg.joints}
        self.samples = 0
        self.log_path = Path(log_path) if log_path is not None else None
        self._log = CycleLog(None)
        self.bus = MotorBus(cfg.port, cfg.baudrate, cfg.ids, cfg.latency_timer_ms)
        self._saved_sched: tuple[int, int] | None = None
        try:
            self._saved_sched = enter_realtime(cfg.realtime_priority)
            self._log = CycleLog(self.log_path)
            open_port(self.bus)
            self._tick_offset = bring_up(self.bus, cfg, self._cals)
            self._read_state(event="setup")
            for k, cal in enumerate(self._cals):
                cal.reset_state(self._x[k])
        except BaseException as e:
            self._safe_stop(f"setup failed: {e}")
            raise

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

    def _read_state(self, event: str = "") -> tuple[float, int]:
        """Sync-read the state with bounded retries; returns (latency s, retries used)."""
        t0 = time.perf_counter()
        res, retries = self._retrying(lambda: self.bus.sync_read(STATE_REGISTERS), "reads")
        faults.check_alerts(self.bus, self.config, res.errors)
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
                faults.raise_if_port_lost(e)
                self._failures += 1
                retries += 1
                if self._failures > self.config.max_retries:
                    limit = self.config.max_retries
                    raise HardwareError(
                        f"{self._failures} consecutive failed {what} (max_retries={limit}); last: {e}"
                    ) from None

    def _check_health(self) -> list[str]:
        """After a step (at most every HEALTH_PERIOD_S): :func:`faults.check_health`, then a tripped
        Bus Watchdog recovered (returns ``["watchdog"]``)."""
        health = faults.check_health(self.bus, self.config)
        if health is None:
            return []
        self._hw_status, tripped = health
        return self._recover_watchdog(tripped)

    def _after_stall(self) -> list[str]:
        """The host was silent longer than the watchdog allows: check and re-arm before commanding."""
        tripped = faults.tripped_watchdogs(self.bus, self._ids)
        if tripped == []:
            self._last_io = time.perf_counter()
        return self._recover_watchdog(tripped or [])

    def _recover_watchdog(self, tripped: list[int]) -> list[str]:
        """Clear and re-arm the tripped Bus Watchdogs (logged); the motion restarts from rest.

        Returns ``["watchdog"]`` if any had tripped, else ``[]``."""
        if not tripped:
            return []
        self._log_event(
            f"watchdog_tripped on ids {tripped}: cleared and re-armed, velocity reference reset to 0"
        )
        faults.rearm_watchdogs(self.bus, self.config)
        self._v_cmd = np.zeros(3)
        self._residual = np.zeros(3)
        self.watchdog_recoveries += 1
        self._last_io = time.perf_counter()
        return ["watchdog"]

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
        now = wait_until(self._deadline)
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

    def _log_row(self, cycle: int, u: np.ndarray, v: np.ndarray, units: np.ndarray, w: float, r: float,
                 lateness: float, retries: int, event: str) -> None:  # fmt: skip
        self.samples += 1
        t = time.perf_counter() - self._t0
        self._log.cycle(t, self._t_cycle - self._t0, self._step_count, cycle, u, v, units, self._x,
                        self._loads, self._ticks, (w, r, lateness), retries, event)  # fmt: skip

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
        self._log.flush()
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
        self._log.flush()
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

    def _log_event(self, text: str) -> None:
        self._log.event(time.perf_counter() - self._t0, self._step_count, text)

    def _safe_stop(self, reason: str) -> None:
        """Best-effort: stop, torque off, close port, log it, close the log. Never raises."""
        if self._closed:
            return
        self.last_error = reason
        self._shutdown(reason)

    def _shutdown(self, reason: str) -> None:
        """Stop the motors, close the port, write the ``safe_stop`` log row, close the log."""
        outcome = faults.stop_motors(self.bus, self.config)
        try:
            self._log_event(f"safe_stop: {reason}; {outcome}")
        except Exception:  # noqa: BLE001
            pass
        self._log.close()
        leave_realtime(self._saved_sched)
        self._saved_sched = None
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


__all__ = ["LOG_COLUMNS", "DynamixelBackend", "HardwareError"]
