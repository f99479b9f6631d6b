"""The main job: the paper's reach task with SCP open loop, SCP-MPC and PD side by side.

Start [0, 0, 0.05] m, goal [0.5, 0.5, 1.5] m, ``ReachBoom-v0`` (accel model, dt = 0.1 s) with the
paper's moderate limits by default; the SCP planner uses the authors' P, Q, R, N = 100 (10 s). Every
policy runs the whole window (``duration``) so the plots compare like with like (paper Figs. 6-8);
success and time to goal are those of the env (3 cm, slow end-effector).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import reachboom_gym  # noqa: F401  (registers the envs)
from policies.evaluation import EvaluationReport, count_violations, paper_reach_suite, run_episode, summarize
from policies.mpc import MPCPolicy
from policies.open_loop import OpenLoopPolicy
from policies.pd import PDPolicy
from studies.plots import plot_efforts, plot_joints, plot_paths_3d

#: Actuator limits so large the plant never clips (the paper's unsaturated PD), rad/s^2, rad/s^2, m/s^2.
UNCLIPPED = (1e6, 1e6, 1e6)


@dataclass(frozen=True)
class DemoConfig:
    """Settings of :func:`run_demo`.

    Attributes:
        out_dir: where the PNGs, JSON and markdown go.
        actuator_limits: ``strict`` / ``moderate`` / ``lenient`` (paper §5.2).
        duration: simulated time per policy, s.
        horizon_s: SCP and MPC horizon, s (paper: 10 s).
        plots: write the figures.
        pd_unclipped: run PD as in the paper, on a plant without actuator limits (its limit
            violations are still counted against the task's limits); False: the env clips it.
    """

    out_dir: Path = Path("out/demo")
    actuator_limits: str = "moderate"
    duration: float = 20.0
    horizon_s: float = 10.0
    plots: bool = True
    pd_unclipped: bool = True


@dataclass
class DemoResult:
    """Outputs of :func:`run_demo`: the evaluation report, the SCP plan summary and written files."""

    report: EvaluationReport
    plan: dict[str, Any]
    files: list[Path]


def run_demo(config: DemoConfig = DemoConfig(), progress: bool = True) -> DemoResult:
    """Run SCP (open loop), SCP-MPC and PD on the paper's reach task; write table, JSON and plots."""
    if not (np.isfinite(config.duration) and config.duration > 0):
        raise ValueError(f"duration must be > 0 s, got {config.duration!r}")
    env_kwargs: dict[str, Any] = {"actuator_limits": config.actuator_limits}
    env = gym.make("ReachBoom-v0", **env_kwargs)
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    n = max(1, int(round(config.horizon_s / cfg.dt)))
    scp = OpenLoopPolicy.from_env(env, N=n)
    policies = {
        "SCP (open loop)": scp,
        "SCP-MPC": MPCPolicy.from_env(env, horizon_s=config.horizon_s),
        "PD (Kp = Kv = 5, unsaturated)": PDPolicy.from_env(env),
    }
    steps = max(1, int(round(config.duration / cfg.dt)))
    episode = paper_reach_suite()[0]
    records = []
    for name, pol in policies.items():
        if isinstance(pol, PDPolicy) and config.pd_unclipped:
            # the paper's PD has no actuator limits: run it on a plant that does not clip, and count
            # its violations against the task's limits
            run_env = gym.make("ReachBoom-v0", actuator_limits=UNCLIPPED)
        else:
            run_env = env
        rec = run_episode(run_env, pol, episode, name, True, continue_after_success=True, max_steps=steps)
        if run_env is not env:
            assert rec.requested is not None and rec.states is not None and rec.applied is not None
            rec.limit_violations = int(np.sum(np.any(np.abs(rec.requested) > cfg.u_max_array, axis=1)))
            rec.constraint_violations = count_violations(env, list(rec.states), rec.applied)
            run_env.close()
        records.append(rec)
        if progress:
            print(f"  ran {name}: success {rec.success}, final error {rec.final_error:.4f} m")
    report = EvaluationReport("ReachBoom-v0", records, {r.policy: summarize([r]) for r in records})
    res = scp.last_result
    assert res is not None
    plan = {
        "status": res.status,
        "iterations": res.iterations,
        "cost": res.cost,
        "solve_time_ms": res.solve_time * 1e3,
        "solver": scp.planner.config.solver,
        "constraint_max": res.constraint_max,
    }
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "demo.json", out / "demo.md"]
    report.write(files[0], files[1])
    with files[1].open("a") as fh:
        fh.write(
            f"\nSCP plan: {res.status} in {res.iterations} iterations, J = {res.cost:.6g}, "
            f"{res.solve_time * 1e3:.1f} ms ({plan['solver']}).\n\n"
            "Constraint-violation steps count every step beyond a limit of the env on the true state "
            "(actuators, joint range and stops, joint speeds, and commands asking a joint for more than its "
            "speed limit). SCP and SCP-MPC plan with the joint-speed limits (the safe default); the paper's "
            "problem has none and deploys the boom at ~0.41 m/s, 2.4x its 0.17 m/s deploy rate "
            "(`scp_paper` and `mpc_paper` in `scripts/evaluate.py`). PD runs unclipped, as in the paper.\n"
        )
    if config.plots:
        recs = report.episodes
        q_goal = _goal_joints(env)
        units = ("rad/s²", "rad/s²", "m/s²")
        title = f"Paper reach task, {config.actuator_limits} limits"
        files += [
            plot_paths_3d(recs, out / "demo_paths_3d.png", title),
            plot_joints(recs, cfg.dt, out / "demo_joints.png", q_goal),
            plot_efforts(recs, cfg.dt, cfg.u_max, out / "demo_efforts.png", units),
        ]
    env.close()
    return DemoResult(report, plan, files)


def _goal_joints(env: gym.Env) -> np.ndarray:
    obs, _ = env.reset(seed=0, options=paper_reach_suite()[0].options)
    return np.asarray(obs[6:9], dtype=float)
