"""Library side of the hardware scripts: build the env on the motors, run a policy, summarise a log.

Scripts (``scripts/run_hardware.py``, ``play_plan.py``, ``plot_hardware.py``) are thin wrappers around
these functions. Nothing here imports the ``policies`` package: a policy is any object with
``reset()`` and ``predict(obs) -> (action, state)``. The log readers need no ``hardware`` extra (the
backend is imported where an env is built).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.config import ROCK_GRASP_GOAL, ROCK_GRASP_INIT

#: The paper's §6 rock-grasp task as env reset options (Cartesian start and goal, m).
ROCK_GRASP_OPTIONS: dict[str, Any] = {"init": ROCK_GRASP_INIT, "goal": ROCK_GRASP_GOAL}


@dataclass
class EpisodeResult:
    """What one hardware episode did.

    Attributes:
        success: the env reported success (end-effector within tolerance, slow).
        steps: env steps taken.
        final_distance: end-effector distance to the goal at the end, m.
        wall_time: episode duration, s.
        policy_time_median, policy_time_max: policy compute time per step, s.
        error: the hardware error that ended the episode early, if any.
        measured: measured states (steps + 1, 6).
        reset_time: how long the reset move took, s.
        retries: bus retries over the episode (reset excluded).
        events: the backend's events over the episode (``watchdog``, ``reset:watchdog``: a tripped
            Bus Watchdog cleared and re-armed, in a step or in the reset before it).
    """

    success: bool
    steps: int
    final_distance: float
    wall_time: float
    policy_time_median: float
    policy_time_max: float
    error: str | None = None
    measured: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    reset_time: float = 0.0
    retries: int = 0
    events: list[str] = field(default_factory=list)


@contextlib.contextmanager
def hardware_env(
    config: DynamixelConfig | str | Path,
    port: str | None = None,
    log_path: str | Path | None = None,
    dt: float = 0.1,
    **env_kwargs: Any,
) -> Iterator[Any]:
    """``gym.make("ReachBoom-v0", backend=DynamixelBackend(...))`` as a context manager (closes it)."""
    import gymnasium as gym

    import reachboom_gym  # noqa: F401 - registers the envs
    from reachboom_gym.backends.dynamixel.backend import DynamixelBackend

    backend = DynamixelBackend(config, dt=dt, port=port, log_path=log_path)
    try:
        env = gym.make("ReachBoom-v0", backend=backend, dt=dt, **env_kwargs)
    except BaseException:
        backend.close()
        raise
    try:
        yield env
    finally:
        env.close()


#: Host-side settings against the emulator, which shares this machine's CPU with the host: a shorter USB
#: latency term, and a Bus Watchdog tolerant of scheduler stalls a real bus would not see.
EMULATOR_HOST_OVERRIDES: dict[str, float] = {"latency_timer_ms": 4.0, "bus_watchdog_s": 0.5}


def add_hardware_args(ap: argparse.ArgumentParser) -> None:
    """The command-line options every hardware script shares: --port, --config, --dt, --emulate, --home,
    --out (see :func:`cli_hardware_env`)."""
    from reachboom_gym.backends.dynamixel.config import prototype_config_path

    ap.add_argument("--port", default=None, help="serial device (default: the config's)")
    ap.add_argument("--config", default=str(prototype_config_path()), help="hardware TOML")
    ap.add_argument("--dt", type=_positive, default=0.1, help="control period, s")
    ap.add_argument(
        "--emulate", action="store_true", help="run against a freshly started emulator (on a pty)"
    )
    ap.add_argument(
        "--home",
        action="store_true",
        help="after a power-up the boom's multi-turn position is lost: retract it to the config's "
        "home_length and pass --home to take it to be there",
    )
    ap.add_argument(
        "--out", type=Path, default=Path("out/hardware"), help="output folder (default out/hardware)"
    )


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be > 0 s, got {text!r}")
    return v


def cli_hardware_env(
    stack: contextlib.ExitStack, args: argparse.Namespace, log_path: Path, **config_overrides: Any
) -> tuple[DynamixelConfig, Any]:
    """The config and the open hardware env of parsed :func:`add_hardware_args` options.

    ``--home`` or ``--emulate`` assume the boom at its home length; ``--emulate`` starts an emulator of
    the config (closed with ``stack``) and applies :data:`EMULATOR_HOST_OVERRIDES`. The env is closed
    with ``stack``.

    Args:
        stack: the caller's exit stack.
        args: parsed options.
        log_path: the backend's CSV log.
        **config_overrides: :meth:`DynamixelConfig.from_toml` overrides.

    Raises:
        ValueError: a bad config (file, key, type or value named) or option.
        HardwareError: the port cannot be opened, the motors do not answer, the boom is not homed (the
            message names ``--home``) -- each after a safe stop.
    """
    if args.home or args.emulate:
        config_overrides.setdefault("homing", "assume_home")
    cfg = DynamixelConfig.from_toml(args.config, **config_overrides)
    port = args.port
    if args.emulate:
        from reachboom_gym.backends.emulator import EmulatorProcess

        if args.port is not None:
            raise ValueError("give --emulate or --port, not both (--emulate starts its own emulator)")
        port = stack.enter_context(EmulatorProcess(cfg)).port
        cfg = cfg.replace(**EMULATOR_HOST_OVERRIDES)
    env = stack.enter_context(hardware_env(cfg, port=port, log_path=log_path, dt=args.dt))
    return cfg, env


def run_episode(
    env: Any, policy: Any, options: dict[str, Any] | None = None, max_steps: int = 200, progress: bool = True
) -> EpisodeResult:
    """Run ``policy`` on ``env`` from ``options`` (default the rock-grasp task) until it ends.

    A :class:`~reachboom_gym.backends.dynamixel.backend.HardwareError` in the reset or a step ends the
    episode (the backend has already stopped safely) and is reported in ``error``.
    """
    from tqdm import tqdm

    from reachboom_gym.backends.dynamixel.backend import HardwareError

    t_reset = time.perf_counter()
    try:
        obs, info = env.reset(options=options or ROCK_GRASP_OPTIONS)
    except HardwareError as e:
        return EpisodeResult(False, 0, float("nan"), 0.0, 0.0, 0.0, error=f"reset: {e}")
    reset_time = time.perf_counter() - t_reset
    policy.reset()
    xs = [np.asarray(obs[:6], dtype=float)]
    times: list[float] = []
    t0 = time.perf_counter()
    success, error, steps, retries = False, None, 0, 0
    events: list[str] = []
    bar = tqdm(total=max_steps, desc="hardware", disable=not progress, leave=False)
    try:
        for k in range(1, max_steps + 1):
            steps = k
            tp = time.perf_counter()
            action, _ = policy.predict(obs, deterministic=True)
            times.append(time.perf_counter() - tp)
            obs, _, terminated, truncated, info = env.step(action)
            xs.append(np.asarray(obs[:6], dtype=float))
            binfo = info.get("backend", {})
            retries += int(binfo.get("retries", 0))
            events += list(binfo.get("events", []))
            bar.update(1)
            if terminated or truncated:
                success = bool(info.get("is_success", False))
                break
    except HardwareError as e:
        error = str(e)
    finally:
        bar.close()
    goal = np.asarray(obs[9:12], dtype=float)
    dist = float(np.linalg.norm(np.asarray(obs[12:15], dtype=float) - goal))
    return EpisodeResult(
        success=success,
        steps=steps,
        final_distance=dist,
        wall_time=time.perf_counter() - t0,
        policy_time_median=float(np.median(times)) if times else 0.0,
        policy_time_max=float(np.max(times)) if times else 0.0,
        error=error,
        measured=np.asarray(xs),
        reset_time=reset_time,
        retries=retries,
        events=events,
    )


def read_log(path: str | Path) -> dict[str, np.ndarray]:
    """The backend's CSV log as float columns (control-loop samples only; events dropped)."""
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["cycle"] not in ("", "-1") and r["q_0"]]
    if not rows:
        raise ValueError(f"{path}: no control-loop samples")
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k != "event"}


def summarize_log(path: str | Path, period: float | None = None) -> dict[str, float]:
    """Timing statistics of a backend log: period jitter, lateness, read/write latency (s), retries.

    Jitter is |actual cycle period - nominal| over consecutive cycles (including across steps), from
    the cycles' start times (``t_cycle``: when the sync write went out; logs without it use ``t``, the
    end of each cycle, which adds the read latency's variation). Lateness is how far each cycle started
    after its slot of the fixed schedule; ``late_2ms_frac`` the fraction of cycles more than 2 ms late.
    """
    log = read_log(path)
    t = log["t_cycle"] if "t_cycle" in log else log["t"]
    d = np.diff(t)
    nominal = period if period is not None else float(np.median(d))
    jitter = np.abs(d - nominal)
    late = log["lateness_s"]
    return {
        "samples": float(t.size),
        "period_s": nominal,
        "jitter_p50_s": float(np.percentile(jitter, 50)),
        "jitter_p99_s": float(np.percentile(jitter, 99)),
        "jitter_max_s": float(np.max(jitter)),
        "lateness_p50_s": float(np.percentile(late, 50)),
        "lateness_p99_s": float(np.percentile(late, 99)),
        "late_2ms_frac": float(np.mean(late > 2e-3)),
        "read_median_s": float(np.median(log["read_s"])),
        "read_p99_s": float(np.percentile(log["read_s"], 99)),
        "write_median_s": float(np.median(log["write_s"])),
        "cycle_median_s": float(np.median(log["read_s"] + log["write_s"])),
        "retries": float(np.sum(log["retries"])),
    }


def save_plan_csv(states: np.ndarray, inputs: np.ndarray, dt: float, path: str | Path) -> Path:
    """Write a nominal plan (states (N+1, 6), inputs (N, 3)) as CSV: t, q_0..2, qd_0..2, u_0..2."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["t"]
            + [f"q_{k}" for k in range(3)]
            + [f"qd_{k}" for k in range(3)]
            + [f"u_{k}" for k in range(3)]
        )
        for k, x in enumerate(states):
            u = inputs[k] if k < len(inputs) else np.zeros(3)
            w.writerow([f"{k * dt:.6f}", *(f"{v:.8g}" for v in x), *(f"{v:.8g}" for v in u)])
    return path


def read_plan_csv(path: str | Path) -> dict[str, np.ndarray]:
    """A plan written by :func:`save_plan_csv`, as float columns."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
