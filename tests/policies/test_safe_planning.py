"""Safe by default (speed limits for every model, the paper's problem a preset), honest statuses,
executable plans (TV-LQR gains, tracking) and the harness's speed-demand count (issue #17)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from policies.evaluation import Episode, count_violations, run_episode
from policies.mpc import MPCPolicy
from policies.open_loop import OpenLoopPolicy
from policies.registry import make_policy, policy_names
from policies.scp import STATUSES, ScpConfig, SCPPlanner
from reachboom_gym.config import ACTUATOR_LIMIT_PRESETS, PAPER_REACH_GOAL, PAPER_REACH_INIT
from reachboom_gym.model import inverse_kinematics

X0 = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0])


def _paper_task() -> tuple[np.ndarray, np.ndarray]:
    q0, qg = (inverse_kinematics(np.array(p)) for p in (PAPER_REACH_INIT, PAPER_REACH_GOAL))
    return np.r_[q0, np.zeros(3)], np.r_[qg, np.zeros(3)]


@pytest.mark.parametrize("env_id", ["ReachBoom-v0", "ReachBoomTorque-v0"])
def test_default_planners_constrain_joint_speeds_and_the_paper_is_a_preset(env_id: str) -> None:
    env = gym.make(env_id)
    assert ScpConfig().speed_limits and not ScpConfig.paper().speed_limits
    assert SCPPlanner.from_env(env).config.speed_limits
    assert MPCPolicy.from_env(env, horizon_s=2.0).planner.config.speed_limits
    assert OpenLoopPolicy.from_env(env).planner.config.speed_limits
    assert not SCPPlanner.from_env(env, preset="paper").config.speed_limits
    assert not MPCPolicy.from_env(env, horizon_s=2.0, preset="paper").planner.config.speed_limits
    with pytest.raises(ValueError, match="unknown planner preset"):
        SCPPlanner.from_env(env, preset="fast")


def test_safe_plan_holds_the_speed_limits_the_paper_plan_exceeds() -> None:
    x0, xg = _paper_task()
    qd_max = np.asarray(ScpConfig().params.qd_max)
    safe, paper = SCPPlanner().plan(x0, xg), SCPPlanner(ScpConfig.paper()).plan(x0, xg)
    assert safe.status == paper.status == "converged", (safe.message, paper.message)
    assert np.max(np.abs(safe.states[:, 3:]) / qd_max) <= 1.0
    assert np.max(np.abs(paper.states[:, 5])) > 2.0 * qd_max[2]  # the paper's plan: ~0.41 m/s
    assert safe.final_error <= 0.03 and safe.constraint_max["qd_max"] <= 0.0
    assert "qd_max" in safe.binding  # the safe plan rides the deployer's speed


@pytest.mark.parametrize(
    ("goal", "joint"),
    [((0.5, 0.5, 5.0), 2), ((10.0, 0.2, 1.0), 0)],
    ids=["d3=5m", "theta1=10rad"],
)
@pytest.mark.parametrize("preset", ["safe", "paper"])
def test_a_goal_outside_the_range_is_never_converged(goal: tuple, joint: int, preset: str) -> None:
    xg = np.r_[goal, np.zeros(3)]
    res = SCPPlanner(ScpConfig(**({} if preset == "safe" else {"speed_limits": False}))).plan(X0, xg)
    assert res.status == "goal_not_reached", res.message
    assert res.status in STATUSES and not res.success
    assert (
        res.final_error > 0.03 and f"q[{joint}]" in res.message and "outside the joint range" in res.message
    )
    assert res.binding  # what holds it: the range, or the speed and actuator limits on the way
    if preset == "paper" and joint == 2:
        assert "q_range" in res.binding and res.states[-1, 2] == pytest.approx(2.0, abs=1e-3)


def test_strict_limits_and_a_short_horizon_end_short_of_the_goal() -> None:
    x0, xg = _paper_task()
    res = SCPPlanner(ScpConfig(u_max=ACTUATOR_LIMIT_PRESETS["strict"], N=20)).plan(x0, xg)
    assert res.status == "goal_not_reached", res.message
    assert res.final_error > 0.1 and "u_max" in res.binding
    assert f"{res.final_error:.3g} m from the goal" in res.message


def test_a_start_outside_the_range_raises_a_clear_error() -> None:
    with pytest.raises(ValueError, match=r"joint 2 position 0\.04 is outside the joint range"):
        SCPPlanner().plan(np.array([0.0, 0.0, 0.04, 0.0, 0.0, 0.0]), np.r_[0.3, 0.3, 1.0, 0, 0, 0])
    inside = SCPPlanner(ScpConfig(N=20)).plan(np.array([0.0, 0.0, 0.05 - 1e-9, 0, 0, 0]), X0)
    assert inside.states[0, 2] == 0.05  # a hair beyond (float noise) is clamped


def test_torque_plans_carry_their_tracking_gains_and_accel_plans_none() -> None:
    env = gym.make("ReachBoomTorque-v0", gravity="mars")
    res = SCPPlanner.from_env(env, N=70).plan(X0, np.r_[0.3, 0.3, 1.0, 0.0, 0.0, 0.0])
    assert res.status == "converged", res.message
    assert res.gains is not None and res.gains.shape == (70, 3, 6) and np.all(np.isfinite(res.gains))
    assert SCPPlanner(ScpConfig(N=20)).plan(X0, np.r_[0.3, 0.3, 1.0, 0, 0, 0]).gains is None


def test_tracking_an_earth_torque_plan_ends_at_the_goal_where_open_loop_drifts() -> None:
    """The loaded boom is open-loop unstable: replayed inputs of a converged plan drift; the plan's
    TV-LQR gains hold it (OpenLoopPolicy tracks by default on torque models)."""
    env = gym.make("ReachBoomTorque-v0", gravity="earth")
    tracked = OpenLoopPolicy.from_env(env, N=60)
    assert tracked.feedback and not OpenLoopPolicy.from_env(gym.make("ReachBoom-v0")).feedback
    u_max = np.asarray(env.unwrapped.config.u_max)
    for seed in (0, 1):
        rec = run_episode(env, tracked, Episode(seed), continue_after_success=True, max_steps=60)
        plan = tracked.last_result
        assert plan is not None and plan.status == "converged", plan.message
        replay = OpenLoopPolicy(tracked.planner, plan=plan, feedback=False)
        rec_open = run_episode(env, replay, Episode(seed), continue_after_success=True, max_steps=60)
        assert rec.final_error <= 0.01 and rec.constraint_violations == 0 and rec.limit_violations == 0
        assert rec_open.final_error > 0.03
        assert np.all(np.array(rec.peak_u) <= u_max)


def test_harness_counts_speed_demand_on_the_true_state() -> None:
    env = gym.make("ReachBoom-v0")
    qd_max = np.asarray(env.unwrapped.config.params.qd_max)
    x = np.zeros((3, 6))
    x[:, 2] = 1.0
    x[:, 5] = qd_max[2] - 0.01  # 1 cm/s below the deployer's limit
    ok = np.array([[0.0, 0.0, 0.05], [0.0, 0.0, -0.5]])  # asks for qd_max - 0.005, and slows down
    assert count_violations(env, x, ok) == 0
    fast = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.0]])  # asks for qd_max + 0.04: the motor saturates
    assert count_violations(env, x, fast) == 1
    assert count_violations(env, x, ok, contacts=np.array([[0, 0, 0], [0, 0, -1]])) == 1
    torque = gym.make("ReachBoomTorque-v0")
    assert count_violations(torque, x, fast) == 0  # a torque is not a speed demand


def test_registry_keeps_one_default_mpc_the_safe_and_robust_one() -> None:
    names = set(policy_names())
    assert {"mpc", "mpc_bare", "scp", "scp_paper", "mpc_paper", "pd", "pd_saturated"} <= names
    gone = {"mpc_speed_limited", "mpc_offset_free", "mpc_kf", "mpc_robust_speed_limited", "mpc_robust"}
    assert not names & gone
    env = gym.make("ReachBoom-v0")
    robust = make_policy("mpc", env)
    qd_max = np.asarray(env.unwrapped.config.params.qd_max)
    backed_off = np.array([0.8, 0.8, 0.7]) * qd_max
    np.testing.assert_allclose(robust.planner.config.params.qd_max, backed_off)
    np.testing.assert_allclose(robust.estimator.speed_demand_max, backed_off)
    assert make_policy("mpc_paper", env).estimator is None
