"""Hardware benchmarks: the control loop through the Protocol 2.0 emulator with the real SDK.

* one sync write + sync read cycle of three motors (median, p99) over the pty, and the emulator's own
  serve time per request (so the pty + Python share of a cycle is known);
* 50 Hz loop period jitter (p50, p99, max) from the backend's logged cycle start times, beside the
  *floor*: the same deadline wait with no I/O at all, run right after for as many cycles. On a
  virtual machine whose vCPUs are descheduled by the host, the floor's tail is the machine's, and no
  loop can beat it;
* 100 Hz sustained with the MPC (accel) in the loop on the rock-grasp task (achieved step rate, and
  the fraction of cycles that started > 2 ms after their slot), plain and at real-time priority;
* what a real bus costs: bytes per cycle / baud (computed; with the fastest loop the bus budget of
  :mod:`reachboom_gym.backends.dynamixel.budget` allows at 0.1 s steps), and the cycle measured with the
  emulator modelling serial transfer time at 57600 and 1 000 000 baud.

The loops run the prototype config at 1 Mbaud (the backend refuses 50 Hz at the prototype's 57600).

Everything runs against the emulator in a child process on the same machine; on a shared machine the
tails reflect the scheduler as much as the code (the load average is recorded on every row).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from reachboom_gym.backends.dynamixel.backend import DynamixelBackend
from reachboom_gym.backends.dynamixel.budget import max_rate_hz as budget_max_rate_hz
from reachboom_gym.backends.dynamixel.bus import BusError, MotorBus
from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.dynamixel.runner import read_log, summarize_log
from reachboom_gym.backends.emulator import EmulatorProcess
from studies.benchmarks import Row, median, percentile, row

SUITE = "hardware"
STATE = ("Present_Load", "Present_Velocity", "Present_Position")
X_START = np.array([0.0, 0.0, 0.15, 0.0, 0.0, 0.0])


def bytes_per_cycle(n_motors: int = 3, read_bytes: int = 10, write_bytes: int = 4) -> dict[str, int]:
    """Protocol 2.0 bytes on the wire for one sync write + one sync read of ``n_motors``.

    Sync write: 14 + n (1 + write_bytes); sync read instruction: 14 + n; each status reply: 11 + read.
    """
    sw = 14 + n_motors * (1 + write_bytes)
    sr = 14 + n_motors
    replies = n_motors * (11 + read_bytes)
    return {"sync_write": sw, "sync_read": sr, "replies": replies, "total": sw + sr + replies}


def _load() -> float:
    return float(os.getloadavg()[0])


def _config(**kw: object) -> DynamixelConfig:
    """The prototype config on a 1 Mbaud bus (what carries the 50-100 Hz loops; the pty itself does not
    limit the rate unless transfer time is modelled), unless ``baudrate`` is given."""
    kw.setdefault("baudrate", 1_000_000)
    return DynamixelConfig.prototype(homing="assume_home", latency_timer_ms=8.0, max_retries=5, **kw)


def _bench_cycle(
    n: int, model_timing: bool, baudrate: int | None = None
) -> tuple[list[float], int, dict[str, float]]:
    """Times of ``n`` sync write + sync read cycles (s), how many failed (timeouts on a busy CPU), and
    the emulator's serve-time record over them."""
    cfg = _config() if baudrate is None else _config(baudrate=baudrate)
    with EmulatorProcess(cfg, model_timing=model_timing) as emu:
        bus = MotorBus(emu.port, cfg.baudrate, cfg.ids, 8.0 if not model_timing else 16.0)
        bus.open()
        failed = 0
        try:
            for i in cfg.ids:
                bus.write("Return_Delay_Time", i, 0)
            out = []
            for k in range(n + 5):
                if k == 5:
                    emu.reset_timing()
                t0 = time.perf_counter()
                try:
                    bus.sync_write("Goal_Velocity", dict.fromkeys(cfg.ids, 0))
                    bus.sync_read(STATE)
                except BusError:
                    failed += 1
                    continue
                if k >= 5:
                    out.append(time.perf_counter() - t0)
                time.sleep(0.002)
            serve = emu.timing()
        finally:
            bus.close()
    return out, failed, serve


def deadline_floor(n: int, period: float) -> dict[str, float]:
    """Period jitter of the backend's own deadline wait alone (no I/O, no work): ``n`` cycles, s.

    What the machine allows: any loop's jitter includes this (scheduler and hypervisor delays).
    """
    from reachboom_gym.backends.dynamixel.realtime import wait_until

    starts = np.empty(n)
    deadline = time.perf_counter() + period
    for k in range(n):
        starts[k] = wait_until(deadline)
        deadline += period
    jitter = np.abs(np.diff(starts) - period)
    late = starts - (starts[0] + period * np.arange(n))
    return {
        "jitter_p50_s": float(np.percentile(jitter, 50)),
        "jitter_p99_s": float(np.percentile(jitter, 99)),
        "jitter_max_s": float(np.max(jitter)),
        "late_2ms_frac": float(np.mean(late > 2e-3)),
    }


def _bench_loop(steps: int, rate_hz: float, realtime: int = 0) -> dict[str, float]:
    """The backend's loop at ``rate_hz`` (0.1 s steps) through the emulator, then the floor."""
    cfg = _config(rate_hz=rate_hz, realtime_priority=realtime)
    with tempfile.TemporaryDirectory() as d, EmulatorProcess(cfg) as emu:
        log = Path(d) / "loop.csv"
        with DynamixelBackend(cfg, dt=0.1, port=emu.port, log_path=log) as be:
            be.reset(X_START)
            emu.reset_timing()
            for k in range(steps):
                be.step(np.array([0.05, -0.05, 0.15]) * (1 if (k // 10) % 2 == 0 else -1))
        emu_timing = emu.timing()
        s = summarize_log(log, period=1.0 / rate_hz)
    floor = deadline_floor(int(s["samples"]), 1.0 / rate_hz)
    out = dict(s)
    out.update({f"emu_{k}": v for k, v in emu_timing.items()})
    out.update({f"floor_{k}": v for k, v in floor.items()})
    return out


def _bench_mpc(steps: int, realtime: int = 0) -> dict[str, float]:
    import gymnasium as gym

    import reachboom_gym  # noqa: F401
    from policies.mpc import MPCPolicy
    from reachboom_gym.backends.dynamixel.runner import ROCK_GRASP_OPTIONS

    cfg = _config(rate_hz=100.0, realtime_priority=realtime)
    with tempfile.TemporaryDirectory() as d, EmulatorProcess(cfg) as emu:
        be = DynamixelBackend(cfg, dt=0.01, port=emu.port, log_path=Path(d) / "mpc.csv")
        env = gym.make("ReachBoom-v0", backend=be, dt=0.01, max_episode_steps=steps)
        policy = MPCPolicy.from_env(env, horizon_s=1.0, speed_limits=True)
        obs, _ = env.reset(options=ROCK_GRASP_OPTIONS)
        policy.reset()
        t_policy = []
        t0 = time.perf_counter()
        n = 0
        success = False
        for k in range(1, steps + 1):
            n = k
            tp = time.perf_counter()
            action, _ = policy.predict(obs)
            t_policy.append(time.perf_counter() - tp)
            obs, _, term, trunc, info = env.step(action)
            if term or trunc:
                success = bool(info.get("is_success"))
                break
        wall = time.perf_counter() - t0
        env.close()
        s = summarize_log(Path(d) / "mpc.csv", period=0.01)
        log = read_log(Path(d) / "mpc.csv")
        starts = log["t_cycle"][-n:]  # the steps' cycles (reset cycles come first)
        first_slot = starts[0] - log["lateness_s"][-n:][0]
    return {
        # steps per second from the first step's slot to the last step's start (the loop's own rate;
        # a late first step counts against it), and the caller's view: steps / wall time
        "rate_hz": float((starts.size - 1) / (starts[-1] - first_slot)) if starts.size > 1 else 0.0,
        "wall_rate_hz": n / wall,
        "steps": float(n),
        "late_frac": s["late_2ms_frac"],
        "policy_median_s": float(np.median(t_policy)),
        "policy_p99_s": float(np.percentile(t_policy, 99)),
        "success": float(success),
        "jitter_p99_s": s["jitter_p99_s"],
    }


def _can_realtime() -> bool:
    try:
        param = os.sched_getparam(0)
        policy = os.sched_getscheduler(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, policy, param)
        return True
    except (PermissionError, AttributeError):
        return False


#: SCHED_FIFO priority of the control loop in the real-time rows (the emulated motors run at 10)
RT_PRIORITY = 5


def run(budget: str) -> list[Row]:
    small = budget == "small"
    rows: list[Row] = []
    cyc, cyc_failed, serve = _bench_cycle(100 if small else 1000, model_timing=False)
    rows.append(
        row(
            SUITE,
            "sync write+read cycle, 3 motors, pty (median)",
            median(cyc) * 1e3,
            "ms",
            "<= 2 ms",
            median(cyc) <= 2e-3,
            p99_ms=percentile(cyc, 99) * 1e3,
            failed=cyc_failed,
            load=_load(),
        )
    )
    rows.append(
        row(
            SUITE,
            "emulator's serve time per request (median)",
            serve["serve_p50_s"] * 1e3,
            "ms",
            "",
            None,
            p99_ms=serve["serve_p99_s"] * 1e3,
            max_ms=serve["serve_max_s"] * 1e3,
            requests=serve["serve_n"],
            load=_load(),
        )
    )
    rt = RT_PRIORITY if _can_realtime() else 0
    for prio in (0, rt) if rt else (0,):
        tag = f", SCHED_FIFO {prio}" if prio else ""
        loop = _bench_loop(20 if small else 200, 50.0, realtime=prio)
        rows.append(
            row(
                SUITE,
                f"50 Hz loop period jitter p99 (emulator{tag})",
                loop["jitter_p99_s"] * 1e3,
                "ms",
                "<= 2 ms",
                loop["jitter_p99_s"] <= 2e-3,
                p50_ms=loop["jitter_p50_s"] * 1e3,
                max_ms=loop["jitter_max_s"] * 1e3,
                late_2ms_frac=loop["late_2ms_frac"],
                floor_p99_ms=loop["floor_jitter_p99_s"] * 1e3,
                floor_late_2ms_frac=loop["floor_late_2ms_frac"],
                samples=loop["samples"],
                retries=loop["retries"],
                load=_load(),
            )
        )
        rows.append(
            row(
                SUITE,
                f"floor: the deadline wait alone (no I/O){tag}",
                loop["floor_jitter_p99_s"] * 1e3,
                "ms",
                "",
                None,
                p50_ms=loop["floor_jitter_p50_s"] * 1e3,
                max_ms=loop["floor_jitter_max_s"] * 1e3,
                late_2ms_frac=loop["floor_late_2ms_frac"],
                load=_load(),
            )
        )
        if prio == 0:
            rows.append(
                row(
                    SUITE,
                    "50 Hz loop cycle (write+read) median",
                    loop["cycle_median_s"] * 1e3,
                    "ms",
                    "<= 2 ms",
                    loop["cycle_median_s"] <= 2e-3,
                    read_p99_ms=loop["read_p99_s"] * 1e3,
                    emu_serve_p99_ms=loop["emu_serve_p99_s"] * 1e3,
                    load=_load(),
                )
            )
    for prio in (0, rt) if rt else (0,):
        tag = f", SCHED_FIFO {prio}" if prio else ""
        mpc = _bench_mpc(200 if small else 900, realtime=prio)
        rows.append(
            row(
                SUITE,
                f"100 Hz MPC (accel, N=100) in the loop: rate{tag}",
                mpc["rate_hz"],
                "Hz",
                ">= 99 Hz",
                mpc["rate_hz"] >= 99.0,
                late_2ms_frac=mpc["late_frac"],
                steps=mpc["steps"],
                wall_rate_hz=mpc["wall_rate_hz"],
                mpc_median_ms=mpc["policy_median_s"] * 1e3,
                mpc_p99_ms=mpc["policy_p99_s"] * 1e3,
                jitter_p99_ms=mpc["jitter_p99_s"] * 1e3,
                reached_goal=bool(mpc["success"]),
                load=_load(),
            )
        )
        rows.append(
            row(
                SUITE,
                f"100 Hz MPC loop: cycles > 2 ms late{tag}",
                100.0 * mpc["late_frac"],
                "%",
                "<= 1 %",
                mpc["late_frac"] <= 0.01,
                load=_load(),
            )
        )
    b = bytes_per_cycle()
    for baud in (57600, 1_000_000):
        t = b["total"] * 10.0 / baud
        rows.append(
            row(
                SUITE,
                f"bus time per cycle at {baud} baud (computed, {b['total']} B)",
                t * 1e3,
                "ms",
                "",
                None,
                max_rate_hz=1.0 / t,
                budget_max_rate_hz=budget_max_rate_hz(baud, dt=0.1),
            )
        )
    for baud in (57600, 1_000_000):
        real, real_failed, _ = _bench_cycle(20 if small else 200, model_timing=True, baudrate=baud)
        rows.append(
            row(
                SUITE,
                f"cycle at {baud} baud, transfer time modelled (median)",
                median(real) * 1e3,
                "ms",
                "",
                None,
                p99_ms=percentile(real, 99) * 1e3,
                failed=real_failed,
                load=_load(),
            )
        )
    return rows
