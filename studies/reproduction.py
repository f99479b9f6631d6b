"""Reproduce the paper's experiments (§5 and §6): run them, measure every claim, draw the figures.

The paper is Chen et al.'s "Robust and Safe Trajectory Planning for an Extendable Boom Manipulator".
Everything here runs the project's real parts with the authors' settings (:class:`PaperSettings`):

* **§5.2, Fig. 3-5** (:func:`run_limit_study`): the SCP planner on the reach task [0, 0, 0.05] ->
  [0.5, 0.5, 1.5] m for the strict / moderate / lenient shoulder limits, each plan also played open
  loop through ``ReachBoomEnv`` (the replay must match the plan).
* **§5.3, Fig. 6-8** (:func:`run_pd_comparison`): the paper's unsaturated PD (Kp = Kv = 5) in the same
  env over the same 10 s window, against the moderate SCP plan.
* **§6, Fig. 10-11** (:func:`run_hardware_replay`): the rock-grasp plan [0, 0, 0.15] ->
  [-0.01, -0.07, 0.95] m played through ``DynamixelBackend`` against the Protocol 2.0 emulator (the
  real ``dynamixel_sdk`` over a pseudo-terminal), measured joints and motor loads against the nominal.

:func:`measure_claims` turns the runs into one :class:`Claim` per statement of the paper (what it says,
what we measured, ``holds`` or ``differs``, with the numbers); :data:`PAPER_DIFFERENCES` lists where our
formulation departs from the printed one. :func:`reproduce` does all of it and writes ``results.json``,
``paper_claims.md`` and the PNG figures. Every verdict is computed from the measurements by the rule
written next to it; nothing is tuned to match.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from policies.open_loop import OpenLoopPolicy
from policies.pd import PDPolicy
from policies.scp import PAPER_P, PAPER_Q, PAPER_R, ScpConfig, SCPPlanner, ScpResult
from reachboom_gym.config import (
    ACTUATOR_LIMIT_PRESETS,
    PAPER_REACH_GOAL,
    PAPER_REACH_INIT,
    ROCK_GRASP_GOAL,
    ROCK_GRASP_INIT,
)
from reachboom_gym.model import forward_kinematics, inverse_kinematics
from reachboom_gym.plotting import save_figure
from studies.report import Column, markdown_table

FloatArray = NDArray[np.float64]

#: The paper's three shoulder-limit levels, in the order of its figures.
LEVELS: tuple[str, ...] = ("strict", "moderate", "lenient")
JOINTS: tuple[str, ...] = ("theta1", "theta2", "d3")
JOINT_UNITS: tuple[str, ...] = ("rad", "rad", "m")
INPUT_UNITS: tuple[str, ...] = ("rad/s²", "rad/s²", "m/s²")
#: Verdicts a claim can have ("not run": its experiment was skipped, e.g. no hardware stack).
VERDICTS: tuple[str, ...] = ("holds", "differs", "not run")
#: The paper's reported SCP runtime on a 2022 M2 MacBook Air, s (§5.1).
PAPER_RUNTIME_S: tuple[float, float] = (7.0, 10.0)
#: Present Load resolution of the XL430, fraction of stall torque (0.1 %).
LOAD_RESOLUTION = 0.001
#: §6 text: theta1 moves "around 0.15 rad", theta2 "around 0.02 rad" on the rock-grasp task.
PAPER_ROCK_DISPLACEMENT: tuple[float, float] = (0.15, 0.02)
_COLORS = {"strict": "tab:red", "moderate": "tab:orange", "lenient": "tab:green", "pd": "tab:blue"}


# --------------------------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class PaperSettings:
    """The experiments' settings; the defaults are the authors' (paper §4-§6 and their code).

    Attributes:
        N: horizon (number of inputs); 100.
        dt: control period, s; 0.1 (so the horizon is 10 s).
        P, Q, R: weight diagonals (6,), (6,), (3,): P = 1e3 I, Q = 2 diag(0.01, 0.01, 0.001, 0.001,
            0.001, 0.0001) (authors' code; the printed Q has five entries), R = diag(0.1, 0.1, 0.001).
        trust_radius: infinity-norm trust-region radius on every state and input entry; 1.
        reach_init, reach_goal: §5.1 reach task, Cartesian m.
        rock_init, rock_goal: §6 rock-grasp task, Cartesian m.
        rock_level: the limit level of the rock-grasp plan (§6 does not say; moderate, the §5.3 one).
        pd_kp, pd_kv: §5.3 PD gains (1/s², 1/s); 5 and 5.
        pd_level: the SCP level PD is compared with (§5.3: moderate).
        solver: QP solver of the planner runs that make the figures (``piqp``: the project default).
        timing_solvers: further solvers whose iterations and wall time are reported for claim 1
            (``cvxpy_rebuild`` builds a new CVXPY problem every iteration, as the authors' code does).
        saturation_rtol: an input counts as saturated when |u| >= (1 - rtol) u_max.
        window_s: the "first 2 seconds" of claim 2, s.
        settle_band: settling band, as a fraction of each joint's total move (2 %).
        ee_band: end-effector settling radius around the goal, m (claim 4: convergence speed).
        overshoot_min: overshoot smaller than this fraction of the move counts as none (0.5 %).
        hardware_hold_s: extra time played after the plan on the emulator (zero acceleration), s.
    """

    N: int = 100
    dt: float = 0.1
    P: tuple[float, ...] = PAPER_P
    Q: tuple[float, ...] = PAPER_Q
    R: tuple[float, ...] = PAPER_R
    trust_radius: float = 1.0
    reach_init: tuple[float, float, float] = PAPER_REACH_INIT
    reach_goal: tuple[float, float, float] = PAPER_REACH_GOAL
    rock_init: tuple[float, float, float] = ROCK_GRASP_INIT
    rock_goal: tuple[float, float, float] = ROCK_GRASP_GOAL
    rock_level: str = "moderate"
    pd_kp: float = 5.0
    pd_kv: float = 5.0
    pd_level: str = "moderate"
    solver: str = "piqp"
    timing_solvers: tuple[str, ...] = ("cvxpy_rebuild",)
    saturation_rtol: float = 1e-3
    window_s: float = 2.0
    settle_band: float = 0.02
    ee_band: float = 0.05
    overshoot_min: float = 0.005
    hardware_hold_s: float = 1.0

    def __post_init__(self) -> None:
        if int(self.N) != self.N or self.N < 10:
            raise ValueError(f"N must be an integer >= 10, got {self.N!r}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a finite period > 0 s, got {self.dt!r}")
        for name in ("rock_level", "pd_level"):
            if getattr(self, name) not in ACTUATOR_LIMIT_PRESETS:
                raise ValueError(
                    f"{name} must be one of {sorted(ACTUATOR_LIMIT_PRESETS)}, got {getattr(self, name)!r}"
                )
        for name in ("pd_kp", "pd_kv", "trust_radius", "window_s", "ee_band"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        for name in ("saturation_rtol", "settle_band", "overshoot_min"):
            v = getattr(self, name)
            if not (0 < v < 0.5):
                raise ValueError(f"{name} must be in (0, 0.5), got {v!r}")
        if not (math.isfinite(self.hardware_hold_s) and self.hardware_hold_s >= 0):
            raise ValueError(f"hardware_hold_s must be finite and >= 0 s, got {self.hardware_hold_s!r}")
        ScpConfig(P=self.P, Q=self.Q, R=self.R, N=self.N, dt=self.dt, solver=self.solver)  # validates
        for s in self.timing_solvers:
            ScpConfig(solver=s)

    @property
    def horizon_s(self) -> float:
        """Planning horizon N dt, s."""
        return self.N * self.dt

    def scp_config(self, level: str, solver: str | None = None) -> ScpConfig:
        """The planner's settings for one limit level (the paper's problem, ``ScpConfig.paper``: accel
        model, no joint-speed limits, fixed trust region)."""
        if level not in ACTUATOR_LIMIT_PRESETS:
            raise ValueError(f"unknown limit level {level!r}; accepted: {list(LEVELS)}")
        return ScpConfig.paper(
            dynamics="accel",
            u_max=ACTUATOR_LIMIT_PRESETS[level],
            P=self.P,
            Q=self.Q,
            R=self.R,
            N=self.N,
            dt=self.dt,
            trust_radius=self.trust_radius,
            trust_region="fixed",
            solver=solver or self.solver,
        )


def task_states(init: ArrayLike, goal: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Joint-space start and goal states (6,) at rest for Cartesian start/goal points (3,) in m."""
    q0 = inverse_kinematics(np.asarray(init, dtype=float))
    qg = inverse_kinematics(np.asarray(goal, dtype=float))
    return np.r_[q0, np.zeros(3)], np.r_[qg, np.zeros(3)]


# ------------------------------------------------------------------------------------------- results
@dataclass
class Trajectory:
    """A state/input trajectory at a fixed period.

    Attributes:
        name: label (``strict``, ``pd``, ...).
        dt: period, s.
        states: (T+1, 6) [rad, rad, m, rad/s, rad/s, m/s].
        inputs: (T, 3) joint accelerations [rad/s², rad/s², m/s²], input k held over [k dt, (k+1) dt).
        q0, q_goal: start and goal joints (3,).
    """

    name: str
    dt: float
    states: FloatArray
    inputs: FloatArray
    q0: FloatArray
    q_goal: FloatArray

    @property
    def t(self) -> FloatArray:
        """State times (T+1,), s."""
        return np.arange(self.states.shape[0], dtype=float) * float(self.dt)

    @property
    def p_ee(self) -> FloatArray:
        """End-effector positions (T+1, 3), m."""
        return forward_kinematics(self.states[:, :3])

    @property
    def p_goal(self) -> FloatArray:
        """Goal position (3,), m."""
        return forward_kinematics(self.q_goal)

    @property
    def distance(self) -> FloatArray:
        """End-effector distance to the goal (T+1,), m."""
        return np.linalg.norm(self.p_ee - self.p_goal, axis=1)


@dataclass
class LevelRun:
    """One limit level of the §5.2 study.

    Attributes:
        level: ``strict`` / ``moderate`` / ``lenient``.
        u_max: its limits (3,).
        plan: the planner's result (solver ``settings.solver``).
        trajectory: the plan as a :class:`Trajectory`.
        replay_error: max |x_env - x_plan| when the plan is played open loop in ``ReachBoomEnv``
            (float32 observations), state units.
        timings: solver -> {status, iterations, solve_time_s, cost}, the figure solver included.
        alternatives: solver -> the same plan from each of ``settings.timing_solvers``.
    """

    level: str
    u_max: FloatArray
    plan: ScpResult
    trajectory: Trajectory
    replay_error: float
    timings: dict[str, dict[str, Any]]
    alternatives: dict[str, ScpResult] = field(default_factory=dict)


@dataclass
class HardwareRun:
    """The §6 rock-grasp plan played on the emulated hardware.

    Attributes:
        nominal: the SCP plan (:class:`Trajectory`).
        plan: the planner's result.
        t: measurement times (M,), s from the start of the plan.
        measured: measured states (M, 6).
        loads: Present Load per motor (M, 3), fraction of stall torque (signed).
        commanded_velocity: velocity commands (M, 3), rad/s, rad/s, m/s.
        velocity_limits: the motors' configured speed limits (3,).
        log_path: the backend's CSV log (every loop cycle), or None.
        info: what the replay reported (timing, retries, events).
    """

    nominal: Trajectory
    plan: ScpResult
    t: FloatArray
    measured: FloatArray
    loads: FloatArray
    commanded_velocity: FloatArray
    velocity_limits: FloatArray
    log_path: str | None = None
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class Claim:
    """One statement of the paper checked against our measurement.

    Attributes:
        id: claim number (``1``, ``2a``, ...; 1-6 are the issue's).
        section: where the paper says it (``§5.2, Fig. 4``).
        paper: what the paper says.
        measured: what we measured, in words with the numbers.
        verdict: ``holds``, ``differs`` or ``not run``.
        rule: the rule that decides the verdict from the numbers.
        values: the numbers (JSON-ready).
    """

    id: str
    section: str
    paper: str
    measured: str
    verdict: str
    rule: str
    values: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {list(VERDICTS)}, got {self.verdict!r}")


@dataclass(frozen=True)
class Difference:
    """Where our formulation departs from the paper's printed one, and what that changes."""

    topic: str
    paper: str
    ours: str
    effect: str


# ------------------------------------------------------------------------------------------- metrics
def _check_series(name: str, y: ArrayLike) -> FloatArray:
    arr = np.asarray(y, dtype=float)
    if arr.ndim == 0 or arr.shape[0] < 1 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite non-empty series, got shape {arr.shape}")
    return arr


def saturated_fraction(
    inputs: ArrayLike,
    u_max: ArrayLike,
    dt: float,
    t_start: float = 0.0,
    t_end: float | None = None,
    rtol: float = 1e-3,
) -> FloatArray:
    """Fraction of the inputs held in [t_start, t_end) that sit at their limit, per joint.

    Args:
        inputs: (T, 3) inputs, input k held from t = k dt.
        u_max: limits (3,), same units.
        dt: period, s.
        t_start, t_end: the window, s (None: the end of the inputs).
        rtol: |u| >= (1 - rtol) u_max counts as saturated.

    Returns:
        (3,) fractions in [0, 1].
    """
    u = _check_series("inputs", inputs)
    lim = np.asarray(u_max, dtype=float)
    if u.ndim != 2 or lim.shape != (u.shape[1],) or np.any(lim <= 0):
        raise ValueError(f"need inputs (T, m) and u_max (m,) > 0, got {u.shape} and {lim.shape}")
    tk = np.arange(u.shape[0]) * dt
    end = np.inf if t_end is None else t_end
    sel = (tk >= t_start - 1e-9) & (tk < end - 1e-9)
    if not np.any(sel):
        raise ValueError(f"the window [{t_start}, {t_end}) s holds no input (T = {u.shape[0]}, dt = {dt})")
    return np.mean(np.abs(u[sel]) >= (1.0 - rtol) * lim, axis=0)


def settling_time(t: ArrayLike, error: ArrayLike, band: float) -> float:
    """Earliest time after which |error| stays within ``band`` to the end (NaN if it ends outside).

    Args:
        t: times (T,), s.
        error: errors (T,) in any unit.
        band: the tolerance, same unit, > 0.
    """
    tt, e = _check_series("t", t), np.abs(_check_series("error", error))
    if tt.shape != e.shape or not band > 0:
        raise ValueError(f"need t and error of one shape and band > 0, got {tt.shape}, {e.shape}, {band}")
    outside = np.flatnonzero(e > band)
    if outside.size == 0:
        return float(tt[0])
    last = int(outside[-1])
    return float("nan") if last == e.size - 1 else float(tt[last + 1])


def joint_settling_times(traj: Trajectory, band: float) -> FloatArray:
    """Per-joint settling time (3,), s: within ``band`` x |q_goal - q0| of the goal for good."""
    move = np.abs(traj.q_goal - traj.q0)
    return np.array(
        [settling_time(traj.t, traj.states[:, j] - traj.q_goal[j], band * move[j]) for j in range(3)]
    )


def overshoot(y: ArrayLike, y0: float, y_goal: float) -> tuple[float, float, int]:
    """How far a 1-D trajectory goes past its goal in the direction of motion.

    Args:
        y: trajectory (T,).
        y0, y_goal: start and goal values (y_goal != y0).

    Returns:
        (amount >= 0 in y's unit, amount / |y_goal - y0|, index of the largest excess).
    """
    arr = _check_series("y", y)
    move = y_goal - y0
    if move == 0:
        raise ValueError("overshoot needs y_goal != y0")
    excess = np.sign(move) * (arr - y_goal)
    k = int(np.argmax(excess))
    amount = max(float(excess[k]), 0.0)
    return amount, amount / abs(move), k


def progress_at(traj: Trajectory, time_s: float) -> FloatArray:
    """Fraction of each joint's move done at ``time_s`` (3,): (q(t) - q0) / (q_goal - q0)."""
    k = int(round(time_s / traj.dt))
    if not 0 <= k < traj.states.shape[0]:
        raise ValueError(f"time {time_s} s is outside the trajectory [0, {traj.t[-1]}] s")
    return (traj.states[k, :3] - traj.q0) / (traj.q_goal - traj.q0)


def path_ratio(p: ArrayLike) -> float:
    """Length of a path (T, 3) divided by the distance between its ends (>= 1; 1 is a straight line)."""
    arr = _check_series("p", p)
    if arr.ndim != 2 or arr.shape[0] < 2:
        raise ValueError(f"a path must be (T >= 2, 3), got {arr.shape}")
    chord = float(np.linalg.norm(arr[-1] - arr[0]))
    if chord == 0:
        raise ValueError("the path ends where it starts")
    return float(np.sum(np.linalg.norm(np.diff(arr, axis=0), axis=1)) / chord)


def bound_usage(inputs: ArrayLike, u_max: ArrayLike) -> FloatArray:
    """max_k |u_k| / u_max per joint (3,): <= 1 means every input stayed within its bound."""
    u = _check_series("inputs", inputs)
    return np.max(np.abs(u), axis=0) / np.asarray(u_max, dtype=float)


# ------------------------------------------------------------------------------------------ runs
def _fixed_horizon_env(u_max: Sequence[float], settings: PaperSettings, steps: int) -> Any:
    """ReachBoom-v0 with the given limits that runs ``steps`` steps whatever happens (no success stop).

    The paper compares trajectories over the whole 10 s window, so the success condition is made
    unreachable (1e-9 m / 1e-9 m/s) and a ``TimeLimit`` ends the episode. The plant is the paper's
    §5 one, asked for explicitly (``plant="ideal"``: no speed saturation, no joint stops).
    """
    from gymnasium.wrappers import TimeLimit

    from reachboom_gym.envs.reach_boom import ReachBoomEnv

    env = ReachBoomEnv(
        plant="ideal",
        actuator_limits=tuple(u_max),
        dt=settings.dt,
        goal_tolerance=1e-9,
        speed_tolerance=1e-9,
        max_episode_steps=steps,
    )
    return TimeLimit(env, max_episode_steps=steps)


def _play_in_env(policy: Any, u_max: Sequence[float], settings: PaperSettings, init: Any, goal: Any) -> Any:
    from policies.evaluation import Episode, run_episode

    env = _fixed_horizon_env(u_max, settings, settings.N)
    try:
        ep = Episode(0, {"init": list(init), "goal": list(goal)})
        return run_episode(env, policy, ep, name="replay", keep_trajectory=True)
    finally:
        env.close()


def plan_level(
    settings: PaperSettings, level: str, init: Any, goal: Any, solver: str | None = None
) -> ScpResult:
    """Plan one task (Cartesian start/goal, m) at one limit level; raises if the plan did not converge."""
    x0, xg = task_states(init, goal)
    res = SCPPlanner(settings.scp_config(level, solver)).plan(x0, xg)
    if not res.success:
        raise RuntimeError(
            f"SCP plan for level {level!r} with solver {solver or settings.solver!r}: {res.message}"
        )
    return res


def _as_trajectory(name: str, res: ScpResult, settings: PaperSettings, init: Any, goal: Any) -> Trajectory:
    x0, xg = task_states(init, goal)
    return Trajectory(name, settings.dt, res.states.copy(), res.inputs.copy(), x0[:3], xg[:3])


def run_limit_study(
    settings: PaperSettings | None = None, progress: Callable[[str], None] | None = None
) -> dict[str, LevelRun]:
    """§5.2: plan the reach task at every limit level, time the solvers, replay each plan in the env.

    Args:
        settings: experiment settings (default the authors').
        progress: called with a short message as each run finishes.

    Returns:
        level -> :class:`LevelRun`, in :data:`LEVELS` order.
    """
    s = settings or PaperSettings()
    out: dict[str, LevelRun] = {}
    for level in LEVELS:
        res = plan_level(s, level, s.reach_init, s.reach_goal)
        timings = {s.solver: _timing(res)}
        others: dict[str, ScpResult] = {}
        for solver in s.timing_solvers:
            if solver != s.solver:
                x0, xg = task_states(s.reach_init, s.reach_goal)
                others[solver] = SCPPlanner(s.scp_config(level, solver)).plan(x0, xg)
                timings[solver] = _timing(others[solver])
        traj = _as_trajectory(level, res, s, s.reach_init, s.reach_goal)
        um = ACTUATOR_LIMIT_PRESETS[level]
        rec = _play_in_env(
            OpenLoopPolicy(SCPPlanner(s.scp_config(level)), plan=res), um, s, s.reach_init, s.reach_goal
        )
        assert rec.states is not None
        replay = float(np.max(np.abs(rec.states - res.states)))
        out[level] = LevelRun(level, np.asarray(um, float), res, traj, replay, timings, others)
        if progress is not None:
            progress(f"{level}: {res.iterations} iterations, {res.solve_time:.3f} s")
    return out


def _timing(res: ScpResult) -> dict[str, Any]:
    return {
        "status": res.status,
        "iterations": res.iterations,
        "solve_time_s": res.solve_time,
        "cost": res.cost,
    }


def run_pd_comparison(settings: PaperSettings | None = None) -> Trajectory:
    """§5.3: the paper's PD (Kp, Kv; no actuator limit) on the reach task in ReachBoom-v0 for N steps.

    The env is given limits of 1e6 so that nothing is clipped (the paper's PD is unbounded); the
    recorded inputs are what PD asked for and what the plant received.
    """
    s = settings or PaperSettings()
    free = (1e6, 1e6, 1e6)
    pd = PDPolicy(u_max=free, kp=s.pd_kp, kv=s.pd_kv, saturate=False)
    rec = _play_in_env(pd, free, s, s.reach_init, s.reach_goal)
    assert rec.states is not None and rec.requested is not None and rec.applied is not None
    if not np.array_equal(rec.requested, rec.applied):
        raise RuntimeError("the env clipped a PD action: raise the PD env's limits")
    x0, xg = task_states(s.reach_init, s.reach_goal)
    return Trajectory("pd", s.dt, rec.states, rec.applied, x0[:3], xg[:3])


def plan_rock_grasp(settings: PaperSettings | None = None) -> tuple[ScpResult, Trajectory]:
    """§6: the rock-grasp plan [0, 0, 0.15] -> [-0.01, -0.07, 0.95] m at ``settings.rock_level``."""
    s = settings or PaperSettings()
    res = plan_level(s, s.rock_level, s.rock_init, s.rock_goal)
    return res, _as_trajectory("rock", res, s, s.rock_init, s.rock_goal)


def hardware_available() -> bool:
    """Whether the Dynamixel backend, the emulator and ``dynamixel_sdk`` can be imported."""
    try:
        import dynamixel_sdk  # noqa: F401

        from reachboom_gym.backends.dynamixel.backend import DynamixelBackend  # noqa: F401
        from reachboom_gym.backends.emulator import EmulatorProcess  # noqa: F401
    except ImportError:
        return False
    return True


def run_hardware_replay(
    settings: PaperSettings | None = None, log_dir: str | Path | None = None
) -> HardwareRun:
    """§6, Fig. 10-11: play the rock-grasp plan open loop on the emulated XL430s, measure joints and loads.

    Uses the hardware package's own pieces (``runner.hardware_env`` and ``runner.run_episode``, as
    ``scripts/play_plan.py`` does): ``ReachBoom-v0`` on a ``DynamixelBackend`` with the prototype's TOML
    (velocity mode, 50 Hz, the deployer's 0.17 m/s limit), ``integrate_from = "reference"`` (the plan's
    own velocity profile, clamped only as commands leave, as the paper played its plans), talking the
    real ``dynamixel_sdk`` to the Protocol 2.0 emulator over a pseudo-terminal. Like ``play_plan.py`` on
    the emulator it shortens the USB latency term (a pty has none) and lets the Bus Watchdog wait 0.5 s
    (the emulator shares the host's CPU). The success stop is disabled so the whole plan plays, then
    zero inputs for ``settings.hardware_hold_s``. Runs in real time (about 11 s).

    Args:
        settings: experiment settings.
        log_dir: where the backend's per-cycle CSV log goes (None: a temporary folder, not kept).

    Returns:
        A :class:`HardwareRun` with a sample per internal loop cycle (50 Hz), read from the log.
    """
    import tempfile

    from reachboom_gym.backends.dynamixel.config import DynamixelConfig, prototype_config_path
    from reachboom_gym.backends.dynamixel.runner import (
        EMULATOR_HOST_OVERRIDES,
        hardware_env,
        read_log,
        run_episode,
    )
    from reachboom_gym.backends.emulator import EmulatorProcess

    s = settings or PaperSettings()
    res, nominal = plan_rock_grasp(s)
    cfg = DynamixelConfig.from_toml(prototype_config_path(), integrate_from="reference", homing="assume_home")
    tmp = tempfile.TemporaryDirectory() if log_dir is None else None
    folder = Path(tmp.name if tmp is not None else str(log_dir))
    log_path = folder / "rock_grasp_emulator.csv"
    steps = s.N + int(round(s.hardware_hold_s / s.dt))
    options = {"init": list(s.rock_init), "goal": list(s.rock_goal)}
    try:
        with EmulatorProcess(cfg, q0=nominal.q0) as emu:
            cfg = cfg.replace(**EMULATOR_HOST_OVERRIDES, max_retries=5)
            with hardware_env(
                cfg,
                port=emu.port,
                log_path=log_path,
                dt=s.dt,
                plant="ideal",  # the paper's episode rule: leaving the range ends the replay
                actuator_limits=ACTUATOR_LIMIT_PRESETS[s.rock_level],
                goal_tolerance=1e-9,
                speed_tolerance=1e-9,
            ) as env:
                policy = OpenLoopPolicy(SCPPlanner(s.scp_config(s.rock_level)), plan=res)
                ep = run_episode(env, policy, options, max_steps=steps, progress=False)
            torque = emu.torque_enabled()
        if ep.error is not None:
            raise RuntimeError(f"the emulated hardware stopped the replay: {ep.error}")
        if ep.steps != steps:
            raise RuntimeError(f"the replay ended after {ep.steps} of {steps} steps (a joint left its range)")
        log = read_log(log_path)
        events = _log_events(log_path)
        kept = str(log_path) if tmp is None else None
    finally:
        if tmp is not None:
            tmp.cleanup()
    period = 1.0 / cfg.rate_hz
    plan_rows = log["step"] >= 1
    t = (log["step"][plan_rows] - 1) * s.dt + (log["cycle"][plan_rows] + 1) * period

    def cols(prefix: str) -> FloatArray:
        return np.column_stack([log[f"{prefix}_{j}"][plan_rows] for j in range(3)])

    measured = np.column_stack((cols("q"), cols("qd")))
    info = {
        "steps": ep.steps,
        "samples": int(t.size),
        "wall_time_s": ep.wall_time,
        "retries": int(np.sum(log["retries"])),
        "lateness_max_s": float(np.max(log["lateness_s"])),
        "events": events,
        "torque_enabled_after": torque,
        "config": "xl430_prototype.toml; integrate_from reference, homing assume_home, latency 4 ms, "
        "5 retries, watchdog 0.5 s",
    }
    return HardwareRun(
        nominal,
        res,
        t,
        measured,
        cols("load"),
        cols("v_cmd"),
        np.asarray(cfg.velocity_limits, float),
        kept,
        info,
    )


def _log_events(path: Path) -> list[str]:
    """Distinct events in a backend log other than the reset moves (watchdog trips, safe stops)."""
    import csv

    with open(path, newline="") as fh:
        found = {r["event"].split(":")[0] for r in csv.DictReader(fh) if r.get("event")}
    return sorted(e for e in found if not e.startswith("reset"))


# -------------------------------------------------------------------------------------------- claims
def _fmt(v: Iterable[float], spec: str = ".3g") -> str:
    return ", ".join(format(float(a), spec) for a in v)


def _levels_str(values: Mapping[str, Any], spec: str = ".3g") -> str:
    return "; ".join(f"{k} {format(float(v), spec)}" for k, v in values.items())


def level_metrics(run: LevelRun, s: PaperSettings) -> dict[str, Any]:
    """The numbers the claims read from one limit level (JSON-ready)."""
    tr, um = run.trajectory, run.u_max
    shoots = [overshoot(tr.states[:, j], tr.q0[j], tr.q_goal[j]) for j in range(3)]
    return {
        "u_max": um.tolist(),
        "iterations": run.plan.iterations,
        "status": run.plan.status,
        "timings": run.timings,
        "saturated_first_window": saturated_fraction(
            tr.inputs, um, s.dt, 0, s.window_s, s.saturation_rtol
        ).tolist(),
        "saturated_after_window": saturated_fraction(
            tr.inputs, um, s.dt, s.window_s, None, s.saturation_rtol
        ).tolist(),
        "saturated_overall": saturated_fraction(tr.inputs, um, s.dt, 0, None, s.saturation_rtol).tolist(),
        "saturated_steps": [
            np.flatnonzero(np.abs(tr.inputs[:, j]) >= (1 - s.saturation_rtol) * um[j]).tolist()
            for j in range(2)
        ],
        "bound_usage": bound_usage(tr.inputs, um).tolist(),
        "ee_settling_s": settling_time(tr.t, tr.distance, s.ee_band),
        "joint_settling_s": joint_settling_times(tr, s.settle_band).tolist(),
        "overshoot": [a for a, _, _ in shoots],
        "overshoot_fraction": [f for _, f, _ in shoots],
        "overshoot_time_s": [k * s.dt for _, _, k in shoots],
        "progress_at_window": progress_at(tr, s.window_s).tolist(),
        "effort": (np.sum(tr.inputs**2, axis=0) * s.dt).tolist(),
        "peak_u": np.max(np.abs(tr.inputs), axis=0).tolist(),
        "path_ratio": path_ratio(tr.p_ee),
        "final_error_m": float(tr.distance[-1]),
        "replay_error": run.replay_error,
    }


def _claim_convergence(m: Mapping[str, dict[str, Any]], s: PaperSettings) -> list[Claim]:
    iters = {lv: {sv: t["iterations"] for sv, t in m[lv]["timings"].items()} for lv in m}
    ok = all(
        t["status"] == "converged" and t["iterations"] <= 10 for lv in m for t in m[lv]["timings"].values()
    )
    times = {lv: {sv: t["solve_time_s"] for sv, t in m[lv]["timings"].items()} for lv in m}
    lo, hi = PAPER_RUNTIME_S
    in_range = all(lo <= v <= hi for d in times.values() for v in d.values())
    it_txt = "; ".join(f"{lv} " + ", ".join(f"{n} ({sv})" for sv, n in d.items()) for lv, d in iters.items())
    t_txt = "; ".join(
        f"{lv} " + ", ".join(f"{v:.3g} s ({sv})" for sv, v in d.items()) for lv, d in times.items()
    )
    return [
        Claim(
            "1",
            "§5.1",
            "SCP converges within 10 iterations for all test cases.",
            f"Iterations: {it_txt}. With the accel model the dynamics are linear, so the first subproblem "
            "already is the whole problem (up to the trust region) and the rest confirm it.",
            "holds" if ok else "differs",
            "holds if every level converged in <= 10 iterations with every solver timed",
            {"iterations": iters},
        ),
        Claim(
            "1b",
            "§5.1",
            "Runtimes of around 7-10 s (2022 M2 MacBook Air).",
            f"Wall time per plan: {t_txt}, on this machine (2 shared x86 cores).",
            "holds" if in_range else "differs",
            "holds if every measured plan time lies in the paper's 7-10 s",
            {"solve_time_s": times, "paper_s": list(PAPER_RUNTIME_S)},
        ),
    ]


def _claim_saturation(m: Mapping[str, dict[str, Any]], s: PaperSettings) -> list[Claim]:
    w = s.window_s
    first = {lv: m[lv]["saturated_first_window"][:2] for lv in m}
    after = {lv: m[lv]["saturated_after_window"][:2] for lv in m}
    overall = {lv: m[lv]["saturated_overall"][:2] for lv in m}

    def txt(d: Mapping[str, list[float]]) -> str:
        return "; ".join(f"{lv} u1 {v[0]:.0%}, u2 {v[1]:.0%}" for lv, v in d.items())

    sm_ok = all(max(first[lv]) >= 0.5 for lv in ("strict", "moderate"))
    len_ok = max(overall["lenient"]) == 0.0
    len_steps = m["lenient"]["saturated_steps"]
    conf_ok = all(max(after[lv]) <= 0.1 for lv in ("strict", "moderate"))
    return [
        Claim(
            "2a",
            "§5.2, Fig. 4",
            f"Moderate and strict limits saturate the shoulder inputs during the first {w:g} s.",
            f"Share of the first {w:g} s at the limit: {txt({k: first[k] for k in ('strict', 'moderate')})}.",
            "holds" if sm_ok else "differs",
            "holds if strict and moderate each hold a shoulder input at its limit >= 50 % of the first "
            f"{w:g} s "
            f"(|u| >= (1 - {s.saturation_rtol:g}) u_max)",
            {"saturated_first_window": first},
        ),
        Claim(
            "2b",
            "§5.2, Fig. 4",
            "With the lenient limit the shoulder inputs do not saturate.",
            f"Share of the horizon at the limit: lenient u1 {overall['lenient'][0]:.0%}, u2 "
            f"{overall['lenient'][1]:.0%}: u1 touches its limit at step(s) {len_steps[0]} only "
            f"(u2 at {len_steps[1] or 'none'}), from the start at rest.",
            "holds" if len_ok else "differs",
            "holds if no lenient shoulder input reaches its limit at any step",
            {"saturated_overall": overall["lenient"], "saturated_steps": len_steps},
        ),
        Claim(
            "2c",
            "§5.2, Fig. 4",
            f"The saturation happens during the first {w:g} s; afterwards the trajectories stabilize.",
            f"Share of the rest of the horizon ({w:g}-{s.horizon_s:g} s) at the limit: {txt(after)}. "
            "The strict plan is bang-bang on θ1: at -u_max, then at +u_max to brake.",
            "holds" if conf_ok else "differs",
            "holds if strict and moderate hold each shoulder input at its limit <= 10 % of the time after "
            f"{w:g} s",
            {"saturated_after_window": after, "saturated_overall": overall},
        ),
    ]


def u3_spread(levels: Mapping[str, LevelRun], solver: str | None = None) -> float:
    """max over level pairs and steps of |u3(a) - u3(b)|, m/s², for the figure plans or another solver's."""
    u3 = {
        lv: (r.trajectory.inputs if solver is None else r.alternatives[solver].inputs)[:, 2]
        for lv, r in levels.items()
    }
    names = list(u3)
    return max(float(np.max(np.abs(u3[a] - u3[b]))) for i, a in enumerate(names) for b in names[i + 1 :])


def _claim_u3(levels: Mapping[str, LevelRun], m: Mapping[str, dict[str, Any]]) -> list[Claim]:
    diff = u3_spread(levels)
    names = list(levels)
    lim = float(levels[names[0]].u_max[2])
    solvers = sorted(set.intersection(*(set(r.alternatives) for r in levels.values())))
    alt = {sv: u3_spread(levels, sv) for sv in solvers}
    alt_txt = "".join(f"; with {sv}: {v:.2g} m/s²" for sv, v in alt.items())
    eff = {lv: m[lv]["effort"] for lv in m}
    d3_eff = [e[2] for e in eff.values()]
    sh_eff = [e[0] + e[1] for e in eff.values()]
    spread = (max(d3_eff) - min(d3_eff)) / max(d3_eff)
    return [
        Claim(
            "3",
            "§5.2, Fig. 4",
            "u3 behaves identically in all three trials (same prismatic limit).",
            f"max |u3(level a) - u3(level b)| over all pairs and steps = {diff:.2g} m/s² "
            f"({diff / lim:.1%} of the limit) in the figure plans{alt_txt}. Identical in theory: with "
            "diagonal P, Q, R, decoupled double integrators and box trust regions the problem splits into "
            "one problem per joint; what is left is QP solver accuracy.",
            "holds" if diff <= 0.01 * lim else "differs",
            "holds if max |u3 difference| <= 1 % of u3_max in the figure plans (the curves coincide on Fig. "
            "4)",
            {"u3_max_abs_difference": diff, "u3_max_abs_difference_by_solver": alt},
        ),
        Claim(
            "7",
            "§5.1",
            "There is a tradeoff between boom extension (d3 effort) and gimbal rotation (θ1, θ2 effort) as "
            "the actuator limits change.",
            f"d3 effort ∫u3² dt: {_levels_str(dict(zip(eff, d3_eff, strict=True)), '.4g')} (spread "
            f"{spread:.1e}); "
            f"shoulder effort ∫(u1² + u2²) dt: {_levels_str(dict(zip(eff, sh_eff, strict=True)), '.3g')}. "
            "The d3 effort cannot change with the shoulder limits (see claim 3), so there is no tradeoff.",
            "holds" if spread > 0.01 else "differs",
            "holds if the d3 effort changes by > 1 % across the levels",
            {"d3_effort": d3_eff, "shoulder_effort": sh_eff},
        ),
    ]


def _claim_convergence_speed(m: Mapping[str, dict[str, Any]], s: PaperSettings) -> list[Claim]:
    ee = {lv: m[lv]["ee_settling_s"] for lv in m}
    js = {lv: m[lv]["joint_settling_s"] for lv in m}
    order = [ee[lv] for lv in LEVELS]
    faster = all(np.isfinite(order)) and order[0] > order[1] > order[2]
    frac = {lv: m[lv]["overshoot_fraction"] for lv in m}
    tshoot = {lv: m[lv]["overshoot_time_s"] for lv in m}
    T = s.horizon_s
    missing = [
        f"{lv} {JOINTS[j]}"
        for lv in m
        for j in range(3)
        if not (s.overshoot_min <= frac[lv][j] <= 0.1 and 0.2 * T <= tshoot[lv][j] <= 0.8 * T)
    ]
    shoot_txt = "; ".join(
        f"{lv} " + ", ".join(f"{JOINTS[j]} {frac[lv][j]:.1%} at {tshoot[lv][j]:.1f} s" for j in range(3))
        for lv in m
    )
    prog = {lv: m[lv]["progress_at_window"] for lv in m}
    p1 = [prog[lv][0] for lv in LEVELS]
    return [
        Claim(
            "4a",
            "§5.2, Fig. 5",
            "More lenient limits allow more aggressive initial trajectories that converge faster toward the "
            "goal.",
            f"Time until the end effector stays within {s.ee_band * 100:g} cm of the goal: "
            f"{_levels_str(ee, '.1f')} s. Joint settling ({s.settle_band:.0%} of the move) θ1, θ2, d3: "
            + "; ".join(f"{lv} {_fmt(v, '.1f')} s" for lv, v in js.items())
            + ".",
            "holds" if faster else "differs",
            f"holds if the {s.ee_band * 100:g} cm settling time falls strictly from strict to moderate to "
            "lenient",
            {"ee_settling_s": ee, "joint_settling_s": js},
        ),
        Claim(
            "4b",
            "§5.2, Fig. 5",
            "All three joints overshoot the goal a little midway through the trajectory, then return.",
            f"Largest overshoot (share of the joint's move, time): {shoot_txt}."
            + (f" No midway overshoot: {', '.join(missing)}." if missing else ""),
            "differs" if missing else "holds",
            f"holds if every level and joint overshoots by {s.overshoot_min:.1%}-10 % of its move, peaking "
            "in "
            f"{0.2 * T:g}-{0.8 * T:g} s",
            {"overshoot_fraction": frac, "overshoot_time_s": tshoot, "no_midway_overshoot": missing},
        ),
        Claim(
            "8",
            "§5.2, Fig. 3",
            "Lenient: immediate, rapid shoulder reorientation toward the goal as the boom extends; strict: "
            "small shoulder moves at first, then a gradual reorientation.",
            f"Share of the θ1 move done at {s.window_s:g} s: "
            f"{_levels_str(dict(zip(LEVELS, p1, strict=True)), '.0%')}; "
            f"of the d3 move: {_levels_str({lv: prog[lv][2] for lv in LEVELS}, '.0%')}.",
            "holds" if p1[0] < p1[1] < p1[2] else "differs",
            f"holds if the θ1 progress at {s.window_s:g} s rises strictly from strict to lenient",
            {"progress_at_window": prog},
        ),
    ]


def pd_metrics(pd: Trajectory, scp: LevelRun, s: PaperSettings) -> dict[str, Any]:
    """PD-vs-SCP numbers of claim 5 (JSON-ready)."""
    peak_pd = np.max(np.abs(pd.inputs), axis=0)
    peak_scp = np.max(np.abs(scp.trajectory.inputs), axis=0)
    shoots = [overshoot(pd.states[:, j], pd.q0[j], pd.q_goal[j]) for j in range(3)]
    k1 = int(round(1.0 / s.dt))
    return {
        "peak_u_pd": peak_pd.tolist(),
        "peak_u_scp": peak_scp.tolist(),
        "peak_ratio": (peak_pd / peak_scp).tolist(),
        "joint_settling_pd_s": joint_settling_times(pd, s.settle_band).tolist(),
        "joint_settling_scp_s": joint_settling_times(scp.trajectory, s.settle_band).tolist(),
        "ee_settling_pd_s": settling_time(pd.t, pd.distance, s.ee_band),
        "ee_settling_scp_s": settling_time(scp.trajectory.t, scp.trajectory.distance, s.ee_band),
        "overshoot_fraction_pd": [f for _, f, _ in shoots],
        "distance_left_at_1s_pd": float(pd.distance[k1] / pd.distance[0]),
        "distance_left_at_1s_scp": float(scp.trajectory.distance[k1] / scp.trajectory.distance[0]),
        "path_ratio_pd": path_ratio(pd.p_ee),
        "path_ratio_scp": path_ratio(scp.trajectory.p_ee),
        "final_error_pd_m": float(pd.distance[-1]),
    }


def _claim_pd(pm: Mapping[str, Any], s: PaperSettings) -> list[Claim]:
    ratio, ts_pd, ts_scp = pm["peak_ratio"], pm["joint_settling_pd_s"], pm["joint_settling_scp_s"]
    faster = all(np.isfinite(ts_pd)) and all(a < b for a, b in zip(ts_pd, ts_scp, strict=True))
    speedup = [b / a for a, b in zip(ts_pd, ts_scp, strict=True)]
    lvl = s.pd_level
    return [
        Claim(
            "5a",
            "§5.3, Fig. 6-7",
            f"PD drives almost immediately toward the goal with peak efforts far above SCP's ({lvl}).",
            f"Peak |u| PD / SCP per joint: {_fmt(ratio, '.1f')} (PD {_fmt(pm['peak_u_pd'], '.3g')}, SCP "
            f"{_fmt(pm['peak_u_scp'], '.3g')}). End-effector distance left after 1 s: PD "
            f"{pm['distance_left_at_1s_pd']:.0%}, SCP {pm['distance_left_at_1s_scp']:.0%}; path length / "
            f"straight line: PD {pm['path_ratio_pd']:.3f}, SCP {pm['path_ratio_scp']:.3f}.",
            "holds"
            if min(ratio) >= 10 and pm["distance_left_at_1s_pd"] < pm["distance_left_at_1s_scp"]
            else "differs",
            "holds if PD's peak |u| is >= 10x SCP's on every joint and PD is closer to the goal after 1 s",
            {
                k: pm[k]
                for k in (
                    "peak_ratio",
                    "peak_u_pd",
                    "peak_u_scp",
                    "distance_left_at_1s_pd",
                    "distance_left_at_1s_scp",
                )
            },
        ),
        Claim(
            "5b",
            "§5.3, Fig. 8",
            "PD settles slightly faster: all joints converge to the goal in less time.",
            f"Joint settling ({s.settle_band:.0%} of the move) θ1, θ2, d3: PD {_fmt(ts_pd, '.1f')} s, SCP "
            f"{_fmt(ts_scp, '.1f')} s: PD is faster by {_fmt(speedup, '.1f')}x, more than 'slightly'.",
            "holds" if faster else "differs",
            "holds if PD settles before SCP on every joint",
            {"joint_settling_pd_s": ts_pd, "joint_settling_scp_s": ts_scp},
        ),
        Claim(
            "5c",
            "§5.3, Fig. 8",
            "PD does not overshoot the goal.",
            f"PD overshoot (share of the move) θ1, θ2, d3: {_fmt(pm['overshoot_fraction_pd'], '.2%')} "
            f"(Kp = Kv = {s.pd_kp:g}: poles {_fmt(np.roots([1, s.pd_kv, s.pd_kp]).real, '.2f')} 1/s, "
            "overdamped).",
            "holds" if max(pm["overshoot_fraction_pd"]) < s.overshoot_min else "differs",
            f"holds if PD overshoots by < {s.overshoot_min:.1%} of the move on every joint",
            {"overshoot_fraction_pd": pm["overshoot_fraction_pd"]},
        ),
        Claim(
            "9",
            "§5.3",
            f"Kp = Kv = {s.pd_kp:g} gives stable PD with settling comparable to the 10 s window.",
            f"PD end-effector within {s.ee_band * 100:g} cm for good after {pm['ee_settling_pd_s']:.1f} s; "
            f"final error {pm['final_error_pd_m'] * 1e3:.2g} mm.",
            "holds" if max(ts_pd) <= s.horizon_s else "differs",
            f"holds if every PD joint settles within the {s.horizon_s:g} s window",
            {"ee_settling_pd_s": pm["ee_settling_pd_s"], "final_error_pd_m": pm["final_error_pd_m"]},
        ),
    ]


def _claim_bounds(m: Mapping[str, dict[str, Any]], levels: Mapping[str, LevelRun]) -> list[Claim]:
    usage = {lv: m[lv]["bound_usage"] for lv in m}
    worst = max(max(v) for v in usage.values())
    replay = max(r.replay_error for r in levels.values())
    return [
        Claim(
            "6",
            "§5.3, Fig. 7",
            "SCP control efforts stay within their bounds over the whole 10 s horizon.",
            "max |u| / u_max per joint: "
            + "; ".join(f"{lv} {_fmt(v, '.6f')}" for lv, v in usage.items())
            + f". Played open loop in ReachBoom-v0 the plans are never clipped and match the planned states "
            f"to {replay:.1g}.",
            "holds" if worst <= 1.0 + 1e-9 else "differs",
            "holds if max |u| / u_max <= 1 on every level, joint and step",
            {"bound_usage": usage, "replay_error": replay},
        )
    ]


def hardware_metrics(hw: HardwareRun) -> dict[str, Any]:
    """Fig. 10-11 numbers of the emulator replay (JSON-ready)."""
    n, t, x = hw.nominal, hw.t, hw.measured
    nom = np.column_stack([np.interp(t, n.t, n.states[:, j]) for j in range(6)])
    err = x[:, :3] - nom[:, :3]
    vlim = hw.velocity_limits
    early = t <= 1.0
    end = t >= n.t[-1] - 1.0
    load_abs = np.abs(hw.loads)
    return {
        "displacement_nominal": (n.q_goal - n.q0).tolist(),
        "displacement_measured_end": (x[-1, :3] - n.q0).tolist(),
        "peak_speed_nominal": np.max(np.abs(n.states[:, 3:]), axis=0).tolist(),
        "peak_speed_measured": np.max(np.abs(x[:, 3:]), axis=0).tolist(),
        "velocity_limits": vlim.tolist(),
        "time_at_speed_limit_s": float(np.sum(np.abs(x[:, 5]) >= 0.95 * vlim[2]) * (t[1] - t[0])),
        "max_tracking_error": np.max(np.abs(err), axis=0).tolist(),
        "final_error": err[-1].tolist(),
        "d3_lag_max_m": float(np.max(nom[:, 2] - x[:, 2])),
        "load_theta2_start": float(np.mean(load_abs[early, 1])),
        "load_theta2_end": float(np.mean(load_abs[end, 1])),
        "load_d3_peak_first_s": float(np.max(load_abs[early, 2])),
        "load_d3_median": float(np.median(load_abs[:, 2])),
        "load_peak": np.max(load_abs, axis=0).tolist(),
        "info": hw.info,
    }


#: §6 claims: id, where, what the paper says.
HARDWARE_CLAIMS: tuple[tuple[str, str, str], ...] = (
    ("10a", "§6, Fig. 10", "θ1 moves around 0.15 rad over the trajectory."),
    ("10b", "§6, Fig. 10", "θ1 on the hardware corresponds excellently with the nominal trajectory."),
    ("10c", "§6, Fig. 10", "θ2 moves only around 0.02 rad (almost negligible)."),
    (
        "10d",
        "§6, Fig. 10",
        "The boom d3 hits its motor's maximum velocity and cannot keep up with the nominal.",
    ),
    ("11a", "§6, Fig. 11", "The load on θ2 builds up as the extending boom's gravity torque grows."),
    ("11b", "§6, Fig. 11", "The boom motor's load spikes on startup (and on contact with the rock)."),
)


def _claim_hardware(hm: Mapping[str, Any] | None) -> list[Claim]:
    if hm is None:
        return [
            Claim(i, sec, p, "not run (no hardware stack)", "not run", "-") for i, sec, p in HARDWARE_CLAIMS
        ]
    dn, dm, err = hm["displacement_nominal"], hm["displacement_measured_end"], hm["max_tracking_error"]
    p1, p2 = PAPER_ROCK_DISPLACEMENT
    vlim, vpk, vnom = hm["velocity_limits"][2], hm["peak_speed_measured"][2], hm["peak_speed_nominal"][2]
    sat = 0.95 * vlim <= vpk <= 1.05 * vlim and vnom > vlim and hm["d3_lag_max_m"] > 0.05
    l_s, l_e = hm["load_theta2_start"], hm["load_theta2_end"]
    spike, med = hm["load_d3_peak_first_s"], hm["load_d3_median"]
    ev = hm["info"].get("events", [])
    note = f" Backend events during the run: {ev}." if ev else ""
    measured = [
        (
            f"Planned θ1 move {dn[0]:.3f} rad: the IK of the printed start and goal gives this (the paper's "
            f"number is read off its hardware plot); measured at the end {dm[0]:.3f} rad.",
            abs(dn[0] - p1) <= 0.3 * p1,
            "holds if the planned θ1 move is within 30 % of 0.15 rad",
            {"displacement_nominal": dn[0], "displacement_measured_end": dm[0]},
        ),
        (
            f"Largest |measured - nominal| θ1 {err[0]:.4f} rad ({err[0] / abs(dn[0]):.0%} of the move): the "
            f"plan's peak θ1 speed {hm['peak_speed_nominal'][0]:.3f} rad/s is near the XL430's 0.024 rad/s "
            f"velocity unit, so the command is quantized.{note}",
            err[0] <= 0.1 * abs(dn[0]),
            "holds if the θ1 tracking error stays within 10 % of the move",
            {"max_tracking_error": err[0]},
        ),
        (
            f"Planned θ2 move {dn[1]:.4f} rad; measured at the end {dm[1]:.4f} rad (largest |measured - "
            f"nominal| {err[1]:.4f} rad): the plan's θ2 speed peaks at {hm['peak_speed_nominal'][1]:.4f} "
            "rad/s, a fraction of one 0.024 rad/s velocity unit, so the quantized commands lose part of it.",
            abs(abs(dn[1]) - p2) <= 0.3 * p2,
            "holds if the planned |θ2 move| is within 30 % of 0.02 rad",
            {"displacement_nominal": dn[1], "displacement_measured_end": dm[1]},
        ),
        (
            f"Nominal boom speed peaks at {vnom:.3f} m/s; measured at {vpk:.3f} m/s against the deployer's "
            f"{vlim:.2f} m/s limit, {hm['time_at_speed_limit_s']:.1f} s at the limit; the boom lags the "
            f"nominal by up to {hm['d3_lag_max_m']:.3f} m and ends {-hm['final_error'][2]:.3f} m short.",
            sat,
            "holds if the nominal exceeds the limit, the measured peak is within 5 % of it and the lag > 5 "
            "cm",
            {
                k: hm[k]
                for k in (
                    "peak_speed_nominal",
                    "peak_speed_measured",
                    "d3_lag_max_m",
                    "time_at_speed_limit_s",
                )
            },
        ),
        (
            f"Mean |load| on θ2 (share of stall torque): first second {l_s:.4f}, last second {l_e:.4f}.",
            l_e >= 2 * l_s and l_e >= 2 * LOAD_RESOLUTION,
            "holds if the θ2 load in the plan's last second is >= 2x the first second's and >= 2 Present "
            "Load units (0.2 %)",
            {"load_theta2_start": l_s, "load_theta2_end": l_e},
        ),
        (
            f"Boom |load| peak in the first second {spike:.3f} vs median {med:.3f} over the run (the "
            "emulator has no rock, so no contact spike).",
            spike >= 2 * med,
            "holds if the first second's boom load peak is >= 2x the run's median",
            {"load_d3_peak_first_s": spike, "load_d3_median": med},
        ),
    ]
    return [
        Claim(i, sec, paper, text, "holds" if ok else "differs", rule, values)
        for (i, sec, paper), (text, ok, rule, values) in zip(HARDWARE_CLAIMS, measured, strict=True)
    ]


def measure_claims(
    levels: Mapping[str, LevelRun],
    pd: Trajectory,
    hardware: HardwareRun | None,
    settings: PaperSettings | None = None,
) -> tuple[list[Claim], dict[str, Any]]:
    """Every claim of the paper checked against the runs.

    Returns:
        (claims in the paper's order, the metrics they read: ``levels``, ``pd``, ``hardware``).
    """
    s = settings or PaperSettings()
    if set(levels) != set(LEVELS):
        raise ValueError(f"need runs for every level {list(LEVELS)}, got {sorted(levels)}")
    m = {lv: level_metrics(levels[lv], s) for lv in LEVELS}
    pm = pd_metrics(pd, levels[s.pd_level], s)
    hm = hardware_metrics(hardware) if hardware is not None else None
    claims = (
        _claim_convergence(m, s)
        + _claim_saturation(m, s)
        + _claim_u3(levels, m)[:1]
        + _claim_convergence_speed(m, s)[:2]
        + _claim_pd(pm, s)[:3]
        + _claim_bounds(m, levels)
        + _claim_u3(levels, m)[1:]
        + _claim_convergence_speed(m, s)[2:]
        + _claim_pd(pm, s)[3:]
        + _claim_hardware(hm)
    )
    return claims, {"levels": m, "pd": pm, "hardware": hm}


# ------------------------------------------------------------------------------------- differences
def printed_ik(p: ArrayLike) -> FloatArray:
    """The paper's printed inverse kinematics (§3.1), arctan and arccos as printed: q (..., 3)."""
    p = np.asarray(p, dtype=float)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    r = np.sqrt(x * x + y * y + z * z)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = np.arctan(-math.sqrt(2) * y / (-x + z))
    t2 = -np.arccos((x + z) / np.sqrt(2 * r * r)) + np.pi / 4
    return np.stack((t1, t2, r), axis=-1)


def paper_differences(settings: PaperSettings | None = None) -> list[Difference]:
    """Where our formulation departs from the paper's printed one, each with what it changes here."""
    s = settings or PaperSettings()
    pts = np.array([s.reach_init, s.reach_goal, s.rock_init, s.rock_goal])
    ik_gap = float(np.max(np.abs(printed_ik(pts) - inverse_kinematics(pts))))
    q_printed = "diag(0.01, 0.01, 0.001, 0.001, 0.0001): five entries for a six-entry state"
    return [
        Difference(
            "State weight Q",
            q_printed,
            f"Q = diag({_fmt(s.Q, 'g')}) = 2·diag(0.01, 0.01, 0.001, 0.001, 0.001, 0.0001), the authors' "
            "code",
            "Q sets how hard the plans push toward the goal; all §5 numbers use the code's Q",
        ),
        Difference(
            "Gravity vector G",
            "G = -∇V (printed), which pushes the boom up; the d3 entry drops the product-rule term",
            "G = +∂V/∂q, with the ½ λ g z_E term",
            "none on §5 (the accel model has no gravity); sets the sign and size of the emulated θ2 load "
            "(Fig. 11)",
        ),
        Difference(
            "Boom density λ",
            "0.12 kg/cm (a 1.5 m boom would weigh 18 kg)",
            "0.12 kg/m (the authors' code)",
            "none on §5; scales the emulated motor loads (Fig. 11)",
        ),
        Difference(
            "Inverse kinematics θ1",
            "arctan(-√2 y / (-x + z)): loses the quadrant when z < x",
            "atan2(-√2 y, z - x); θ2 as printed (arccos written as atan2), branch θ2 <= π/4",
            f"none here: the two agree to {ik_gap:.1g} rad on all four task points (z > x on each)",
        ),
        Difference(
            "Actuator limits",
            "one-sided u1, u2 <= u_max, f3 <= f_max",
            "two-sided |u_i| <= u_max_i (as the figures show), backed off by 1e-6 relative",
            "the plans brake at -u_max; a one-sided bound would allow unbounded braking",
        ),
        Difference(
            "Dynamics",
            "§3 torque model, then §5's acceleration inputs with RK4",
            "§5's model q̈ = u; RK4 at dt = 0.1 s is exact for it, so f_d is linear and SCP's linearization "
            "exact",
            "SCP converges in 2-3 iterations (claim 1); u3 is exactly level-independent (claims 3, 7)",
        ),
        Difference(
            "SCP details not printed",
            "initial guess, stopping rule, solver settings",
            "zero-input rollout guess (the start held); stop when |ΔJ| < 1e-6, the iterate moves < 1e-6 or "
            "the trust region is inactive (exact: the problem is convex); PIQP at 1e-9 "
            "(CVXPY rebuilt every iteration also timed); fixed ∞-norm trust region of radius 1",
            "the converged plan is the convex problem's unique optimum, so none of these change the figures",
        ),
        Difference(
            "Joint ranges",
            "not in the §4 problem",
            "θ1 ∈ [-π, π], θ2 ∈ [-π/2, π/2], d3 ∈ [0.05, 2] m as bounds",
            "only d3 >= 0.05 m is ever active, at the start (the reach task starts there at rest)",
        ),
        Difference(
            "PD simulation",
            "not stated",
            f"PD (Kp = {s.pd_kp:g}, Kv = {s.pd_kv:g}, no limit) acting on ReachBoom-v0's float32 observation "
            "every "
            f"{s.dt:g} s, input held for the period",
            "a continuous-time PD would differ slightly in the first step's peak",
        ),
        Difference(
            "Hardware (§6)",
            "the ReachBot prototype with gripper and rock; 10 trials, ~50 % grasp success; limit level not "
            "stated",
            "DynamixelBackend (prototype TOML, velocity mode, 50 Hz, plan velocities integrated unclamped "
            "and clamped as sent; emulator-only: USB latency term 4 ms, Bus Watchdog 0.5 s, 5 read retries) "
            f"against the Protocol 2.0 emulator; one run; {s.rock_level} limits; no rock, no gripper",
            "Fig. 10-11 show the emulator's physics (velocity saturation, gravity load), not the real "
            "boom's; "
            "grasp success is not reproduced",
        ),
        Difference(
            "Figure numbering",
            "§5.3's text calls the effort plot Fig. 8 and the joint plot Fig. 7; the captions say the "
            "reverse",
            "we follow the captions: Fig. 7 efforts, Fig. 8 joints",
            "none",
        ),
        Difference(
            "Runtime",
            "7-10 s per plan on a 2022 M2 MacBook Air (CVXPY)",
            "2 shared x86 cores; PIQP on a sparse QP built once, and CVXPY rebuilt every iteration",
            "times are not comparable across machines; claim 1b reports ours",
        ),
    ]


# ------------------------------------------------------------------------------------------ figures
def _figure(rows: int, cols: int = 1, height: float = 2.3, width: float = 7.0) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height * rows + 0.6), layout="constrained")


def _save(fig: Any, path: Path) -> Path:
    return save_figure(fig, path)


def _path_axes(fig: Any, trajs: Sequence[tuple[Trajectory, str, str, str]], title: str) -> None:
    ax = fig.add_subplot(projection="3d")
    for tr, label, color, style in trajs:
        p = tr.p_ee
        ax.plot(p[:, 0], p[:, 1], p[:, 2], style, color=color, label=label, lw=1.8)
    p0, pg = trajs[0][0].p_ee[0], trajs[0][0].p_goal
    ax.scatter(*p0, color="k", marker="o", s=25, label="start")
    ax.scatter(*pg, color="k", marker="*", s=90, label="goal")
    ax.plot([0, pg[0]], [0, pg[1]], [0, pg[2]], ":", color="grey", lw=1, label="boom at the goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)


def _series_axes(
    fig: Any,
    curves: Sequence[tuple[FloatArray, FloatArray, str, str, str, bool]],
    ylabels: Sequence[str],
    title: str,
    hlines: Sequence[Sequence[tuple[float, str]]] = (),
) -> list[Any]:
    """Stacked axes; curves are (t, y (T, n), label, color, style, is_step)."""
    axes = fig.subplots(len(ylabels), 1, sharex=True)
    for j, ax in enumerate(axes):
        for t, y, label, color, style, step in curves:
            if step:
                ax.step(t, y[:, j], style, where="post", color=color, label=label, lw=1.5)
            else:
                ax.plot(t, y[:, j], style, color=color, label=label, lw=1.5)
        for v, color in hlines[j] if j < len(hlines) else ():
            ax.axhline(v, color=color, ls=":", lw=1)
        ax.set_ylabel(ylabels[j])
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(fontsize=8, ncol=4, loc="best")
    axes[-1].set_xlabel("time (s)")
    return list(axes)


def _u_steps(tr: Trajectory) -> tuple[FloatArray, FloatArray]:
    """Inputs padded for a post-step plot over [0, T dt]."""
    return np.arange(tr.inputs.shape[0] + 1) * tr.dt, np.vstack((tr.inputs, tr.inputs[-1:]))


def plot_limit_study(levels: Mapping[str, LevelRun], out_dir: str | Path) -> list[Path]:
    """Fig. 3-5 equivalents: end-effector paths, efforts u1..u3, joints, per limit level -> PNG paths."""
    out = Path(out_dir)
    runs = [levels[lv] for lv in LEVELS if lv in levels]
    fig = _figure(1, height=5.2)
    _path_axes(
        fig,
        [(r.trajectory, f"{r.level} (|u1|, |u2| <= {r.u_max[0]:g})", _COLORS[r.level], "-") for r in runs],
        "Fig. 3: end-effector paths from SCP",
    )
    paths = [_save(fig, out / "paper_fig3_paths.png")]
    fig = _figure(3)
    curves = [(*_u_steps(r.trajectory), r.level, _COLORS[r.level], "-", True) for r in runs]
    hl = [[(sg * r.u_max[j], _COLORS[r.level]) for r in runs for sg in (-1, 1)] for j in range(3)]
    _series_axes(
        fig, curves, [f"u{j + 1} ({INPUT_UNITS[j]})" for j in range(3)], "Fig. 4: SCP control efforts", hl
    )
    paths.append(_save(fig, out / "paper_fig4_efforts.png"))
    fig = _figure(3)
    curves = [
        (r.trajectory.t, r.trajectory.states[:, :3], r.level, _COLORS[r.level], "-", False) for r in runs
    ]
    goal = runs[0].trajectory.q_goal
    _series_axes(
        fig,
        curves,
        [f"{JOINTS[j]} ({JOINT_UNITS[j]})" for j in range(3)],
        "Fig. 5: SCP joint trajectories (dotted: goal)",
        [[(float(goal[j]), "k")] for j in range(3)],
    )
    paths.append(_save(fig, out / "paper_fig5_joints.png"))
    return paths


def plot_pd_comparison(pd: Trajectory, scp: LevelRun, out_dir: str | Path) -> list[Path]:
    """Fig. 6-8 equivalents: PD (solid) against SCP at ``scp.level`` (dashed) -> PNG paths."""
    out = Path(out_dir)
    lab = f"SCP {scp.level}"
    fig = _figure(1, height=5.2)
    _path_axes(
        fig,
        [(pd, "PD", _COLORS["pd"], "-"), (scp.trajectory, lab, _COLORS[scp.level], "--")],
        "Fig. 6: PD vs SCP paths",
    )
    paths = [_save(fig, out / "paper_fig6_pd_paths.png")]
    fig = _figure(3)
    curves = [
        (*_u_steps(pd), "PD", _COLORS["pd"], "-", True),
        (*_u_steps(scp.trajectory), lab, _COLORS[scp.level], "--", True),
    ]
    hl = [[(sg * scp.u_max[j], "grey") for sg in (-1, 1)] for j in range(3)]
    _series_axes(
        fig,
        curves,
        [f"u{j + 1} ({INPUT_UNITS[j]})" for j in range(3)],
        "Fig. 7: PD vs SCP control efforts",
        hl,
    )
    paths.append(_save(fig, out / "paper_fig7_pd_efforts.png"))
    fig = _figure(3)
    curves = [
        (pd.t, pd.states[:, :3], "PD", _COLORS["pd"], "-", False),
        (scp.trajectory.t, scp.trajectory.states[:, :3], lab, _COLORS[scp.level], "--", False),
    ]
    _series_axes(
        fig,
        curves,
        [f"{JOINTS[j]} ({JOINT_UNITS[j]})" for j in range(3)],
        "Fig. 8: PD vs SCP joint trajectories (dotted: goal)",
        [[(float(pd.q_goal[j]), "k")] for j in range(3)],
    )
    paths.append(_save(fig, out / "paper_fig8_pd_joints.png"))
    return paths


def plot_hardware(hw: HardwareRun, out_dir: str | Path) -> list[Path]:
    """Fig. 10-11 equivalents: nominal vs measured joints (and boom speed), motor loads -> PNG paths."""
    out = Path(out_dir)
    n = hw.nominal
    fig = _figure(4, height=2.0)
    nom = np.column_stack((n.states[:, :3], n.states[:, 5]))
    meas = np.column_stack((hw.measured[:, :3], hw.measured[:, 5]))
    axes = _series_axes(
        fig,
        [
            (n.t, nom, "nominal (SCP plan)", "k", "--", False),
            (hw.t, meas, "measured (emulator)", "tab:blue", "-", False),
        ],
        ["θ1 (rad)", "θ2 (rad)", "d3 (m)", "ḋ3 (m/s)"],
        "Fig. 10: rock grasp, nominal vs measured joints (emulated XL430s)",
    )
    axes[3].axhline(hw.velocity_limits[2], color="tab:red", ls=":", lw=1.2, label="deployer speed limit")
    axes[3].legend(fontsize=8, loc="best")
    paths = [_save(fig, out / "paper_fig10_hw_joints.png")]
    fig = _figure(1, height=3.2)
    ax = fig.subplots()
    for j, name in enumerate(JOINTS):
        ax.plot(hw.t, 100 * hw.loads[:, j], lw=1.3, label=f"{name} motor")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("Present Load (% of stall torque)")
    ax.set_title("Fig. 11: motor loads while following the plan (emulator)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(_save(fig, out / "paper_fig11_hw_loads.png"))
    return paths


# ------------------------------------------------------------------------------------------- report
#: The claims table's columns (rows: :class:`Claim` as dicts).
CLAIM_COLUMNS: list[Column] = [
    ("#", "id"), ("where", "section"), ("the paper says", "paper"), ("we measured", "measured"),
    ("verdict", "verdict", lambda v: f"**{v}**"),
]  # fmt: skip
#: The "Where we differ" table's columns (rows: :class:`Difference` as dicts).
DIFFERENCE_COLUMNS: list[Column] = [
    ("topic", "topic"), ("the paper (as printed)", "paper"), ("ours", "ours"), ("what it changes", "effect"),
]  # fmt: skip


@dataclass
class ReproductionReport:
    """Everything :func:`reproduce` measured.

    Attributes:
        settings: the experiment settings.
        levels: §5.2 runs by level; pd: the §5.3 PD run; hardware: the §6 replay (None if skipped).
        claims: checked claims; metrics: the numbers they read; differences: formulation differences.
        figures: PNG paths written; elapsed_s: wall time of the whole reproduction.
    """

    settings: PaperSettings
    levels: dict[str, LevelRun]
    pd: Trajectory
    hardware: HardwareRun | None
    claims: list[Claim]
    metrics: dict[str, Any]
    differences: list[Difference]
    figures: list[str] = field(default_factory=list)
    elapsed_s: float = 0.0

    def claim(self, claim_id: str) -> Claim:
        """The claim with this id."""
        for c in self.claims:
            if c.id == claim_id:
                return c
        raise KeyError(f"no claim {claim_id!r}; ids: {[c.id for c in self.claims]}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready results: settings, claims, metrics, differences, trajectories (lists)."""
        trajs: dict[str, Any] = {
            lv: {"states": r.trajectory.states, "inputs": r.trajectory.inputs}
            for lv, r in self.levels.items()
        }
        trajs["pd"] = {"states": self.pd.states, "inputs": self.pd.inputs}
        if self.hardware is not None:
            h = self.hardware
            trajs["rock_nominal"] = {"states": h.nominal.states, "inputs": h.nominal.inputs}
            trajs["rock_measured"] = {"t": h.t, "states": h.measured, "loads": h.loads}
        return _jsonable(
            {
                "paper": "Robust and Safe Trajectory Planning for an Extendable Boom Manipulator (ReachBot)",
                "settings": asdict(self.settings),
                "claims": [asdict(c) for c in self.claims],
                "summary": {v: sum(c.verdict == v for c in self.claims) for v in VERDICTS},
                "metrics": self.metrics,
                "differences": [asdict(d) for d in self.differences],
                "figures": self.figures,
                "elapsed_s": self.elapsed_s,
                "trajectories": trajs,
            }
        )

    def claims_markdown(self) -> str:
        """The claims table (markdown), one row per :class:`Claim`."""
        return "\n".join(markdown_table([asdict(c) for c in self.claims], CLAIM_COLUMNS)) + "\n"

    def differences_markdown(self) -> str:
        """The "Where we differ" table (markdown), one row per difference."""
        return "\n".join(markdown_table([asdict(d) for d in self.differences], DIFFERENCE_COLUMNS)) + "\n"

    def markdown(self, figure_prefix: str = "") -> str:
        """The results page: summary, claims table, rules, differences, figures."""
        s = self.settings
        n = {v: sum(c.verdict == v for c in self.claims) for v in VERDICTS}
        parts = [
            f"Measured by `python scripts/reproduce_paper.py` (N = {s.N}, dt = {s.dt:g} s, P = 1e3·I, "
            f"Q = 2·diag(0.01, 0.01, 0.001, 0.001, 0.001, 0.0001), R = diag(0.1, 0.1, 0.001), ∞-norm trust "
            f"region 1; {self.elapsed_s:.0f} s). {n['holds']} claims hold, {n['differs']} differ"
            + (f", {n['not run']} not run" if n["not run"] else "")
            + ".\n",
            self.claims_markdown(),
            "Each verdict follows a rule fixed in `studies/reproduction.py` (in `results.json` with every "
            "number):\n",
            "\n".join(f"- {c.id}: {c.rule}." for c in self.claims) + "\n",
            "### Where we differ from the paper\n",
            self.differences_markdown(),
        ]
        if self.figures:
            parts.append(
                "### Figures\n\n"
                + "\n".join(f"![{Path(f).stem}]({figure_prefix}{Path(f).name})" for f in self.figures)
                + "\n"
            )
        return "\n".join(parts)


def _jsonable(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, np.generic):
        return _jsonable(o.item())
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def reproduce(
    settings: PaperSettings | None = None,
    out_dir: str | Path = "out/paper",
    docs_dir: str | Path | None = None,
    hardware: bool | None = None,
    figures: bool = True,
    progress: bool = True,
) -> ReproductionReport:
    """Run every experiment, check every claim, write ``results.json``, ``paper_claims.md`` and figures.

    Args:
        settings: experiment settings (default the authors').
        out_dir: output folder (created).
        docs_dir: if given, the repository root whose ``docs/results/paper_claims.md`` and
            ``docs/figures/paper_*.png`` are written too (for the README).
        hardware: run the §6 emulator replay (None: if the hardware stack imports).
        figures: draw the PNG figures.
        progress: show a progress bar.

    Returns:
        The :class:`ReproductionReport` (also written to ``out_dir``).
    """
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    s = settings or PaperSettings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    use_hw = hardware_available() if hardware is None else bool(hardware)
    bar = tqdm(total=4 if use_hw else 3, disable=not progress, desc="reproduce", unit="stage")
    bar.set_postfix_str("SCP limit study")
    levels = run_limit_study(s)
    bar.update(1)
    bar.set_postfix_str("PD comparison")
    pd = run_pd_comparison(s)
    bar.update(1)
    hw = None
    if use_hw:
        bar.set_postfix_str("rock grasp on the emulator (real time)")
        hw = run_hardware_replay(s, log_dir=out)
        bar.update(1)
    claims, metrics = measure_claims(levels, pd, hw, s)
    report = ReproductionReport(s, levels, pd, hw, claims, metrics, paper_differences(s))
    bar.set_postfix_str("figures")
    if figures:
        paths = plot_limit_study(levels, out) + plot_pd_comparison(pd, levels[s.pd_level], out)
        if hw is not None:
            paths += plot_hardware(hw, out)
        report.figures = [str(p) for p in paths]
    bar.update(1)
    bar.close()
    report.elapsed_s = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(report.to_dict(), indent=1) + "\n")
    (out / "paper_claims.md").write_text(report.markdown())
    if docs_dir is not None:
        root = Path(docs_dir)
        (root / "docs" / "results").mkdir(parents=True, exist_ok=True)
        (root / "docs" / "figures").mkdir(parents=True, exist_ok=True)
        for f in report.figures:
            shutil.copyfile(f, root / "docs" / "figures" / Path(f).name)
        (root / "docs" / "results" / "paper_claims.md").write_text(report.markdown("docs/figures/"))
    return report
