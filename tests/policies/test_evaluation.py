"""The evaluation harness: metrics from real episodes, output files, options, bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from policies.evaluation import Episode, evaluate, paper_reach_suite, random_suite, run_episode, summarize
from policies.pd import PDPolicy


def test_metrics_follow_from_the_trajectory(tmp_path: Path) -> None:
    seen = []
    report = evaluate(
        {"pd": "pd", "pd_sat": lambda env: PDPolicy.from_env(env, saturate=True)},
        "ReachBoom-v0",
        suite=paper_reach_suite(),
        progress=False,
        keep_trajectories=True,
        on_episode=seen.append,
    )
    assert [r.policy for r in seen] == ["pd", "pd_sat"]
    env = gym.make("ReachBoom-v0")
    u_max = np.asarray(env.unwrapped.config.u_max)
    r_diag = np.asarray(env.unwrapped.config.R)
    for rec in report.episodes:
        assert rec.requested is not None and rec.applied is not None and rec.states is not None
        assert rec.limit_violations == int(np.sum(np.any(np.abs(rec.requested) > u_max, axis=1)))
        np.testing.assert_allclose(rec.peak_u, np.max(np.abs(rec.requested), axis=0))
        assert rec.effort == pytest.approx(float(np.sum(r_diag * rec.applied**2)))
        assert rec.success and rec.time_to_goal == pytest.approx(rec.steps * 0.1)  # env ends on success
        assert rec.final_error <= 0.03
    m = report.metrics["pd"]
    assert m["success_rate"] == 1.0 and m["limit_violation_steps"] > 0
    assert report.metrics["pd_sat"]["limit_violation_steps"] == 0
    assert m["compute_ms_median"] <= m["compute_ms_p99"] <= m["compute_ms_max"]
    report.write(tmp_path / "r.json", tmp_path / "sub" / "r.md")
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["metrics"]["pd"]["limit_violation_steps"] == m["limit_violation_steps"]
    assert len(data["episodes"]) == 2
    text = (tmp_path / "sub" / "r.md").read_text()
    assert "| pd |" in text and "| pd_sat |" in text


def test_continue_after_success_and_max_steps() -> None:
    env = gym.make("ReachBoom-v0")
    pol = PDPolicy.from_env(env)
    rec = run_episode(env, pol, paper_reach_suite()[0], continue_after_success=True, max_steps=150)
    assert rec.steps == 150 and rec.success and rec.time_to_goal < 15.0
    short = run_episode(env, pol, paper_reach_suite()[0], max_steps=5)
    assert short.steps == 5 and not short.success


def test_suites_are_seeded() -> None:
    assert random_suite(3, seed=7) == [Episode(7), Episode(8), Episode(9)]
    env = gym.make("ReachBoom-v0")
    pol = PDPolicy.from_env(env)
    a = run_episode(env, pol, Episode(11), keep_trajectory=True)
    b = run_episode(env, pol, Episode(11), keep_trajectory=True)
    np.testing.assert_array_equal(a.states, b.states)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="at least one policy"):
        evaluate({}, "ReachBoom-v0")
    with pytest.raises(ValueError, match="suite size"):
        random_suite(0)
    with pytest.raises(ValueError, match="unknown policy"):
        evaluate({"x": "lqr"}, "ReachBoom-v0", suite=1, progress=False)
    with pytest.raises(ValueError, match="a policy must"):
        evaluate({"x": 3}, "ReachBoom-v0", suite=1, progress=False)
    with pytest.raises(ValueError, match="env_kwargs"):
        evaluate({"pd": "pd"}, lambda: gym.make("ReachBoom-v0"), {"dt": 0.1}, suite=1, progress=False)
    with pytest.raises(ValueError, match="max_steps"):
        run_episode(gym.make("ReachBoom-v0"), PDPolicy(u_max=(1, 1, 1)), Episode(0), max_steps=0)
    with pytest.raises(ValueError, match="no episodes"):
        summarize([])


def test_goal_env_dict_observations_run_like_the_flat_env() -> None:
    """ReachBoomGoal-v0 (Dict observations) evaluates every policy kind; same episodes as ReachBoom-v0.

    The goal env has the base env's dynamics, goals and ``info``; only the observation is split into a
    Dict, whose ``observation`` entry is the whole 15-float vector. So the records must agree.
    """
    suite = random_suite(2, seed=3)
    policies = {"pd": "pd", "mpc": "mpc"}
    flat = evaluate(policies, "ReachBoom-v0", suite=suite, progress=False, keep_trajectories=True)
    goal = evaluate(policies, "ReachBoomGoal-v0", suite=suite, progress=False, keep_trajectories=True)
    assert goal.env == "ReachBoomGoal-v0"
    for a, b in zip(flat.episodes, goal.episodes, strict=True):
        assert (a.policy, a.seed, a.success, a.steps) == (b.policy, b.seed, b.success, b.steps)
        assert b.final_error == pytest.approx(a.final_error, rel=1e-9, abs=1e-12)
        assert a.states is not None and b.states is not None
        np.testing.assert_allclose(b.states, a.states, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(np.asarray(b.goal), np.asarray(a.goal))


def test_policies_take_the_goal_env_dict_observation() -> None:
    env = gym.make("ReachBoomGoal-v0")
    obs, _ = env.reset(seed=0)
    pol = PDPolicy.from_env(env)
    a_dict, _ = pol.predict(obs)
    a_flat, _ = pol.predict(obs["observation"])
    np.testing.assert_array_equal(a_dict, a_flat)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}  # a VecEnv's batched Dict observation
    a_batch, _ = pol.predict(batch)
    assert a_batch.shape == (2, 3)
    np.testing.assert_allclose(a_batch[1], a_flat)
    with pytest.raises(ValueError, match="'observation' entry"):
        pol.predict({"achieved_goal": obs["achieved_goal"], "desired_goal": obs["desired_goal"]})


def test_speed_demand_rule_counts_a_command_over_the_limit_not_one_clipped_onto_it() -> None:
    """The one speed-demand rule of the harness and the robustness study: a command that
    ``clip_speed_demand`` put on the limit (to round-off) is no saturation; 1e-9 m/s over is."""
    from policies.base import clip_speed_demand
    from policies.evaluation import speed_demand_exceeded

    rng = np.random.default_rng(3)
    qd_max, u_max, dt = np.array([0.3, 0.3, 0.17]), np.array([0.075, 0.075, 0.5]), 0.1
    qd = rng.uniform(-1.0, 1.0, (500, 3)) * qd_max
    u = clip_speed_demand(np.sign(rng.standard_normal((500, 3))) * u_max, qd, qd_max, dt, u_max)
    assert not speed_demand_exceeded(qd, u, qd_max, dt).any()
    on_limit = np.abs(qd + u * dt) >= qd_max * (1 - 1e-12)
    assert on_limit.any()  # the sample does put commands on the limit
    over = u + np.where(qd + u * dt >= 0, 1e-8, -1e-8)
    assert speed_demand_exceeded(qd, over, qd_max, dt)[np.any(on_limit, axis=1)].all()
