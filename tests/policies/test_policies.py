"""The policy interface, PD, open-loop SCP and SCP-MPC in ReachBoom-v0, and SB3's evaluate_policy."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import reachboom_gym  # noqa: F401
from policies.base import BasePolicy
from policies.evaluation import paper_reach_suite, random_suite, run_episode
from policies.mpc import MPCPolicy
from policies.open_loop import OpenLoopPolicy
from policies.pd import PDPolicy
from policies.registry import make_policy, policy_names, register_policy
from policies.scp import PAPER_Q, ScpConfig, SCPPlanner
from reachboom_gym.config import OBS_SIZE

BUDGET = os.environ.get("REACHBOOM_BUDGET", "full")
#: the MPC closed-loop suite: 20 seeded random goals in full, the first 5 of them in CI
N_GOALS = 5 if BUDGET == "small" else 20


def _env(**kw: object) -> gym.Env:
    return gym.make("ReachBoom-v0", **kw)


def test_pd_unsaturated_exceeds_the_limits_on_the_paper_task() -> None:
    env = _env()
    rec = run_episode(env, PDPolicy.from_env(env), paper_reach_suite()[0])
    u_max = np.asarray(env.unwrapped.config.u_max)
    assert rec.limit_violations > 10
    assert rec.peak_u[0] > 10 * u_max[0]  # the paper's Fig. 8: enormous initial shoulder effort
    sat = run_episode(env, PDPolicy.from_env(env, saturate=True), paper_reach_suite()[0])
    assert sat.limit_violations == 0 and np.all(np.array(sat.peak_u) <= u_max)


def test_pd_law() -> None:
    pol = PDPolicy(u_max=(0.1, 0.1, 0.5), kp=5.0, kv=5.0)
    obs = np.zeros(OBS_SIZE)
    obs[0:3], obs[3:6], obs[6:9] = [0.1, -0.2, 0.5], [0.01, 0.0, -0.1], [0.3, 0.1, 1.0]
    a, state = pol.predict(obs)
    np.testing.assert_allclose(a, 5 * (obs[6:9] - obs[0:3]) - 5 * obs[3:6])
    assert state is None
    sat = PDPolicy(u_max=(0.1, 0.1, 0.5), saturate=True).predict(obs)[0]
    np.testing.assert_allclose(sat, np.clip(a, [-0.1, -0.1, -0.5], [0.1, 0.1, 0.5]))


def test_predict_batches_and_validates() -> None:
    pol = PDPolicy(u_max=(0.1, 0.1, 0.5))
    rng = np.random.default_rng(0)
    batch = rng.normal(size=(4, OBS_SIZE))
    a, _ = pol.predict(batch)
    assert a.shape == (4, 3)
    for i in range(4):
        np.testing.assert_allclose(a[i], pol.predict(batch[i])[0])
    with pytest.raises(ValueError, match="shape"):
        pol.predict(np.zeros(14))
    with pytest.raises(ValueError, match="finite"):
        pol.predict(np.full(OBS_SIZE, np.nan))
    with pytest.raises(ValueError, match="episode_start"):
        pol.predict(batch, episode_start=[True])
    with pytest.raises(ValueError, match="u_max"):
        PDPolicy(u_max=(0.1, -0.1, 0.5))
    with pytest.raises(ValueError, match="kp"):
        PDPolicy(u_max=(0.1, 0.1, 0.5), kp=-1.0)
    with pytest.raises(ValueError, match="unknown PDPolicy"):
        PDPolicy.from_env(_env(), gain=3)
    with pytest.raises(ValueError, match="EnvConfig"):
        PDPolicy.from_env(gym.make("Pendulum-v1"))


def test_registry() -> None:
    assert {"pd", "pd_saturated", "scp", "mpc"} <= set(policy_names())
    assert isinstance(make_policy("mpc", _env()), MPCPolicy)
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("lqr", _env())
    with pytest.raises(ValueError, match="already registered"):
        register_policy("pd", PDPolicy.from_env)


def test_open_loop_plays_the_plan_on_the_paper_task() -> None:
    env = _env()
    pol = OpenLoopPolicy.from_env(env)
    rec = run_episode(env, pol, paper_reach_suite()[0], keep_trajectory=True)
    assert pol.last_result is not None and pol.last_result.status == "converged"
    assert rec.success and rec.limit_violations == 0
    # open loop in a perfect simulator: the env follows the plan's states exactly
    np.testing.assert_allclose(rec.states, pol.last_result.states[: rec.states.shape[0]], atol=1e-5)
    np.testing.assert_allclose(rec.requested, pol.last_result.inputs[: rec.steps], atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["safe", "paper"])
def test_mpc_reaches_random_goals_within_limits(preset: str) -> None:
    env = _env()
    pol = MPCPolicy.from_env(env, preset=preset)
    assert pol.planner.config.speed_limits == (preset == "safe")
    u_max = np.asarray(env.unwrapped.config.u_max)
    qd_max = np.asarray(env.unwrapped.config.params.qd_max)
    fast = 0
    for ep in random_suite(N_GOALS, seed=100):
        rec = run_episode(env, pol, ep, keep_trajectory=True)
        assert rec.success, (ep, rec.final_error)
        assert rec.limit_violations == 0
        assert np.all(np.abs(rec.requested) <= u_max)
        assert all(i["fallback"] is None for i in rec.policy_info)
        demand = np.abs(rec.states[:-1, 3:] + rec.applied * 0.1) / qd_max
        if preset == "safe":  # range, actuator, joint-speed limits and speed demand all held
            assert rec.constraint_violations == 0 and np.max(demand) <= 1.0 + 1e-6
        else:
            fast += rec.constraint_violations > 0
        assert rec.policy_info[0]["cold"] and not rec.policy_info[1]["cold"]
    if preset == "paper":  # the paper's problem asks the boom for more than its deployer can
        assert fast >= 1


def test_mpc_falls_back_and_says_so() -> None:
    # RTI subproblems without virtual control and with speed limits: start beyond the boom's speed
    # limit 1 cm before full extension, where no input can keep it in range -> infeasible every step
    planner = SCPPlanner(ScpConfig(N=20))  # speed limits on by default
    pol = MPCPolicy(planner)
    xg = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    ok = pol.act(np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), xg)
    assert pol.last_info["fallback"] is None and pol.last_info["cold"]
    np.testing.assert_allclose(ok, 0.0, atol=1e-6)
    bad = np.array([0.0, 0.0, 1.99, 0.0, 0.0, 0.6])
    u = pol.act(bad, xg)
    assert pol.last_info["status"] == "infeasible" and pol.last_info["fallback"] == "shifted_plan"
    np.testing.assert_allclose(u, 0.0, atol=1e-6)  # the previous plan's next input
    fresh = MPCPolicy(SCPPlanner(ScpConfig(N=20)))
    u = fresh.act(bad, xg)
    assert fresh.last_info["fallback"] == "brake"
    np.testing.assert_allclose(u, [0.0, 0.0, -0.5])  # -K_b qd, clipped at the boom's limit


def test_mpc_from_env_horizon_and_validation() -> None:
    env = _env()
    assert MPCPolicy.from_env(env).planner.config.N == 100  # the paper's 10 s at dt = 0.1 s
    assert MPCPolicy.from_env(env, horizon_s=3.0).planner.config.N == 30
    with pytest.raises(ValueError, match="horizon_s"):
        MPCPolicy.from_env(env, horizon_s=0.0)
    with pytest.raises(ValueError, match="iterations_per_step"):
        MPCPolicy(SCPPlanner(ScpConfig(N=10)), iterations_per_step=0)
    with pytest.raises(ValueError, match="unknown ScpConfig"):
        MPCPolicy.from_env(env, horizont=3)


def test_mpc_runs_the_torque_env_within_limits() -> None:
    # The same MPC on the torque model by name: plans from the measured state with a fixed arrival
    # time (the torque default), counts it down, and never requests beyond the XL430 limits. The full
    # reach (and its speed) is the torque issue's; measured here: the Mars and Earth reach tasks arrive
    # at 10 s with no limit, range or speed violation.
    env = gym.make("ReachBoomTorque-v0", gravity="mars")
    pol = MPCPolicy.from_env(env, horizon_s=5.0, Q=PAPER_Q)  # paper weights (default: TORQUE_MPC_Q)
    c = pol.planner.config
    assert c.dynamics == "lagrangian" and c.virtual_control and c.speed_limits and pol.arrival == "fixed"
    assert c.substeps == 1  # one 0.1 s RK4 step per period (policies.mpc.TORQUE_MPC_SUBSTEP_S; env: 12)
    obs, info = env.reset(seed=0, options=paper_reach_suite()[0].options)
    d0 = info["distance"]
    arrivals = []
    for _ in range(15):
        a, _ = pol.predict(obs)
        assert pol.last_info["fallback"] is None
        arrivals.append(pol.last_info["arrival_step"])
        obs, _, _, _, info = env.step(a)
        assert not info["clipped"]
        assert max(v for k, v in info["constraints"].items() if k.startswith("action_")) <= 0.0
    assert arrivals == list(range(50, 35, -1))
    assert info["distance"] < d0 - 0.05


def test_receding_mpc_on_accel_keeps_the_full_horizon() -> None:
    pol = MPCPolicy.from_env(_env(), horizon_s=3.0)
    assert pol.arrival == "receding"
    with pytest.raises(ValueError, match="arrival"):
        MPCPolicy.from_env(_env(), arrival="sliding")
    with pytest.raises(ValueError, match="arrival_step"):
        pol.planner.plan(np.r_[0, 0, 0.5, 0, 0, 0], np.r_[0, 0, 1.0, 0, 0, 0], arrival_step=0)


@pytest.mark.parametrize("name", ["pd", "mpc"])
def test_sb3_evaluate_policy_runs_our_policies(name: str) -> None:
    env = Monitor(_env())
    pol = make_policy(name, env)
    assert isinstance(pol, BasePolicy)
    rewards, lengths = evaluate_policy(pol, env, n_eval_episodes=2, return_episode_rewards=True)
    assert len(rewards) == 2 and all(np.isfinite(rewards)) and all(n > 10 for n in lengths)
    mean, std = evaluate_policy(pol, env, n_eval_episodes=2)
    assert np.isfinite(mean) and mean < 0  # the paper reward is minus a cost


def test_batched_mpc_keeps_one_memory_per_env() -> None:
    env = _env()
    pol = MPCPolicy.from_env(env, horizon_s=3.0)
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    a, _ = pol.predict(np.stack((o1, o2)), episode_start=[True, True])
    assert set(pol.infos) == {0, 1}
    single = MPCPolicy.from_env(env, horizon_s=3.0).predict(o2)[0]
    np.testing.assert_allclose(a[1], single, atol=1e-7)


def test_mpc_projects_a_start_beyond_the_stops_and_falls_back_instead_of_raising() -> None:
    """A measurement beyond a joint stop (a noisy reading: the joint cannot be there) is projected into
    the range; on the torque model a start far outside once raised "initial guess must be finite"."""
    env = _env()
    pol = MPCPolicy.from_env(env, horizon_s=3.0)
    xg = np.array([0.3, 0.3, 1.0, 0.0, 0.0, 0.0])
    u = pol.act(np.array([0.0, 0.2, 0.04, 0.0, 0.0, -0.1]), xg)
    assert pol.last_info["projected"] and pol.last_info["fallback"] is None
    assert np.all(np.abs(u) <= np.asarray(env.unwrapped.config.u_max))
    torque = gym.make("ReachBoomTorque-v0", gravity="earth")
    for x in ([0.16, -2.3, 2.12, 0.0, 0.0, 0.0], [0.93, -1.44, 3.2, 0.0, 0.0, 0.0]):
        tp = MPCPolicy.from_env(torque, horizon_s=3.0)
        u = tp.act(np.array(x), xg)  # no ValueError: a plan from the projected state, or the brake
        assert tp.last_info["projected"] and np.all(np.isfinite(u))
        assert np.all(np.abs(u) <= np.asarray(torque.unwrapped.config.u_max))
    with pytest.raises(ValueError, match="outside the joint range"):
        pol.planner.plan(np.array([0.0, 0.2, 0.04, 0.0, 0.0, 0.0]), xg)


def test_mpc_and_planner_print_nothing(capfd: pytest.CaptureFixture[str]) -> None:
    """No solver output on stdout or stderr: feasible, infeasible and torque plans, and MPC steps."""
    xg = np.array([0.3, 0.3, 1.0, 0.0, 0.0, 0.0])
    SCPPlanner(ScpConfig(N=20)).plan(np.zeros(6) + [0, 0, 0.05, 0, 0, 0], xg)
    SCPPlanner(ScpConfig(N=20)).plan(np.array([0.0, 0.0, 1.99, 0.0, 0.0, 0.6]), xg)  # infeasible
    SCPPlanner(ScpConfig(N=20, solver="osqp")).plan(np.array([0.0, 0.0, 1.99, 0.0, 0.0, 0.6]), xg)
    torque = gym.make("ReachBoomTorque-v0", gravity="earth")
    pol = MPCPolicy.from_env(torque, horizon_s=3.0)
    obs, _ = torque.reset(seed=0)
    for _ in range(3):
        obs, *_ = torque.step(pol.predict(obs)[0])
    MPCPolicy.from_env(torque, horizon_s=3.0).act(np.array([0.16, -2.3, 2.12, 0.0, 0.0, 0.0]), xg)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_open_loop_plans_from_a_start_projected_into_the_range() -> None:
    """A noisy first reading below d_min (the retracted start under sensor noise) is planned from the
    projected state instead of raising the planner's out-of-range ValueError."""
    env = _env()
    pol = OpenLoopPolicy.from_env(env)
    obs, _ = env.reset(seed=3)
    obs = np.array(obs, dtype=float)
    obs[2] = env.unwrapped.config.params.d_min - 8e-4  # 0.8 mm beyond the stop
    u, _ = pol.predict(obs)
    assert pol.last_result is not None and pol.last_result.states[0, 2] == env.unwrapped.config.params.d_min
    assert np.all(np.abs(u) <= np.asarray(env.unwrapped.config.u_max) + 1e-12)
