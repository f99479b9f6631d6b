"""ReachBoom-v0 / ReachBoomTorque-v0: arguments, observation, clipping, bad input, options, episode end."""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from reachboom_gym.config import EnvConfig, split_observation
from reachboom_gym.envs import CONSTRAINT_NAMES, ReachBoomEnv
from reachboom_gym.model import BoomParams, discrete_step, forward_kinematics, inverse_kinematics, jacobian
from tests.envs.helpers import rollout

INFO_KEYS = {
    "applied_action",
    "requested_action",
    "clipped",
    "constraints",
    "violation",
    "out_of_range",
    "cost_state",
    "cost_input",
    "p_ee",
    "distance",
    "is_success",
    "contact",
    "backend",
}


def make(**kwargs: object) -> ReachBoomEnv:
    env = ReachBoomEnv(**kwargs)  # type: ignore[arg-type]
    env.reset(seed=0)
    return env


# ------------------------------------------------------------------------------------------ arguments
def test_unknown_kwarg_raises() -> None:
    with pytest.raises(TypeError):
        gym.make("ReachBoom-v0", gravty="mars")


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dynamics": "quantum"},
        {"gravity": "jupiter"},
        {"actuator_limits": "crazy"},
        {"actuator_limits": (1.0, 2.0)},
        {"actuator_limits": (1.0, -2.0, 3.0)},
        {"dynamics": "lagrangian", "actuator_limits": "moderate"},
        {"dt": 0.0},
        {"dt": float("nan")},
        {"substeps": 0},
        {"max_episode_steps": 0},
        {"reward": "huge"},
        {"goal_tolerance": -1.0},
        {"goal_region": {"q_low": (-1, -1, 0.3), "q_high": (1, 1, 2.5)}},
        {"goal_region": {"centre": 1}},
        {"render_mode": "ascii"},
        {"plant": "real"},
        {"plant": None},
    ],
)
def test_bad_kwargs_raise_value_error(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        ReachBoomEnv(**kwargs)  # type: ignore[arg-type]


def test_config_from_kwargs() -> None:
    env = ReachBoomEnv(
        actuator_limits="strict", dt=0.05, max_episode_steps=50, reward="dense", gravity="moon"
    )
    c = env.config
    assert isinstance(c, EnvConfig)
    assert c.u_max == (0.025, 0.025, 0.5) and c.dt == 0.05 and c.max_episode_steps == 50
    assert c.reward == "dense" and c.params.gravity == pytest.approx(1.62) and c.substeps == 1
    assert ReachBoomEnv(actuator_limits=(0.1, 0.2, 0.3)).config.u_max == (0.1, 0.2, 0.3)
    assert ReachBoomEnv(actuator_limits="lenient").config.u_max == (0.25, 0.25, 0.5)
    t = ReachBoomEnv(dynamics="lagrangian").config
    assert t.u_max == BoomParams().torque_max and t.substeps == 12
    assert np.allclose(env.action_space.high, c.u_max) and np.all(
        env.action_space.high <= np.asarray(c.u_max)
    )


# ---------------------------------------------------------------------------------------- observation
def test_observation_layout_and_start() -> None:
    env = ReachBoomEnv()
    obs, info = env.reset(seed=1)
    assert obs.shape == (15,) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    parts = split_observation(obs)
    np.testing.assert_allclose(parts["q"], [0.0, 0.0, 0.05], atol=1e-7)
    np.testing.assert_array_equal(parts["qd"], 0.0)
    np.testing.assert_allclose(parts["p_ee"], [0.0, 0.0, 0.05], atol=1e-7)
    np.testing.assert_allclose(parts["p_goal"], forward_kinematics(parts["q_goal"]), atol=1e-6)
    assert set(info) == INFO_KEYS and not info["clipped"]
    np.testing.assert_array_equal(info["applied_action"], 0.0)


def test_step_matches_model_and_fields() -> None:
    env = make()
    x0 = env.state
    a = np.array([0.05, -0.03, 0.4])
    obs, reward, terminated, truncated, info = env.step(a)
    x1 = discrete_step(x0, a, 0.1, env.config.params, "accel")
    np.testing.assert_array_equal(env.state, x1)
    parts = split_observation(obs)
    np.testing.assert_allclose(parts["q"], x1[:3], rtol=1e-6)
    np.testing.assert_allclose(info["p_ee"], forward_kinematics(x1[:3]), atol=1e-12)
    assert info["distance"] == pytest.approx(np.linalg.norm(info["p_ee"] - env.p_goal))
    e = x1 - np.concatenate((env.q_goal, np.zeros(3)))
    assert info["cost_state"] == pytest.approx(float(e @ (np.asarray(env.config.Q) * e)))
    assert info["cost_input"] == pytest.approx(float(a @ (np.asarray(env.config.R) * a)))
    assert reward == pytest.approx(-(info["cost_state"] + info["cost_input"]))
    assert set(info) == INFO_KEYS and set(info["constraints"]) == set(CONSTRAINT_NAMES)
    assert not (terminated or truncated or info["clipped"] or info["violation"])


def test_constraint_values() -> None:
    env = make()
    _, _, _, _, info = env.step(env.config.u_max)  # exactly at the limits: not clipped, g = 0
    g = info["constraints"]
    assert not info["clipped"] and not info["violation"]
    assert g["action_theta1"] == 0.0 and g["action_theta2"] == 0.0 and g["action_d3"] == 0.0
    q = env.state[:3]
    assert g["lower_d3"] == pytest.approx(0.05 - q[2]) and g["upper_theta1"] == pytest.approx(q[0] - math.pi)
    for _ in range(5):  # the boom is asked past its 0.17 m/s limit: the motor saturates, a violation
        _, _, terminated, _, info = env.step([0.0, 0.0, 0.5])
    cap = env.config.params.qd_saturation[2]  # 0.1716 m/s, the boom's qd_max too
    assert env.state[5] == pytest.approx(cap, rel=1e-12) and info["constraints"]["speed_d3"] <= 1e-12
    assert info["constraints"]["speed_demand_d3"] > 0 and info["violation"] and not terminated
    ideal = make(plant="ideal")
    for _ in range(5):  # the ideal plant goes faster: the speed itself is the violation, not an episode end
        _, _, terminated, _, info = ideal.step([0.0, 0.0, 0.5])
    assert info["constraints"]["speed_d3"] > 0 and info["violation"] and not terminated


# ----------------------------------------------------------------------------------- clipping and input
def test_clipping_is_recorded_and_applied() -> None:
    env = make()
    x0 = env.state
    req = np.array([1.0, -3.0, 0.1])
    _, _, _, _, info = env.step(req)
    assert info["clipped"]
    np.testing.assert_array_equal(info["requested_action"], req)
    np.testing.assert_array_equal(info["applied_action"], [0.075, -0.075, 0.1])
    np.testing.assert_array_equal(env.state, discrete_step(x0, [0.075, -0.075, 0.1], 0.1, env.config.params))
    req[0] = 0.0  # info holds a copy of the request
    assert info["requested_action"][0] == 1.0


@pytest.mark.parametrize(
    "action",
    [[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0], [0.0, 0.0, -np.inf], [0.0, 0.0], [[0.0, 0.0, 0.0]], 0.1],
)
def test_bad_actions_raise_and_leave_state(action: object) -> None:
    env = make()
    env.step([0.01, 0.01, 0.1])
    before, goal = env.state, env.p_goal
    with pytest.raises(ValueError):
        env.step(action)  # type: ignore[arg-type]
    np.testing.assert_array_equal(env.state, before)
    np.testing.assert_array_equal(env.p_goal, goal)
    env.step([0.0, 0.0, 0.0])  # still usable


# ---------------------------------------------------------------------------------------- reset options
def test_reset_options_cartesian_and_joint() -> None:
    env = ReachBoomEnv()
    obs, _ = env.reset(seed=0, options={"init": [0.0, 0.0, 0.15], "goal": [0.5, 0.5, 1.5]})
    parts = split_observation(obs)
    np.testing.assert_allclose(parts["p_ee"], [0.0, 0.0, 0.15], atol=1e-6)
    np.testing.assert_allclose(parts["p_goal"], [0.5, 0.5, 1.5], atol=1e-6)
    np.testing.assert_allclose(env.q_goal, inverse_kinematics(np.array([0.5, 0.5, 1.5])), atol=1e-12)
    q = np.array([0.3, -0.2, 0.8])
    env.reset(options={"init_q": [0.1, 0.1, 0.5], "goal_q": q})
    np.testing.assert_allclose(env.state, [0.1, 0.1, 0.5, 0, 0, 0])
    np.testing.assert_array_equal(env.q_goal, q)


@pytest.mark.parametrize(
    "options",
    [
        {"goal": [0.0, 0.0, 2.5]},  # beyond the 2 m reach
        {"goal": [0.0, 0.0, 0.01]},  # inside the retracted length
        {"goal": [-1.0, 0.0, -1.0]},  # needs theta2 = -3 pi / 4, outside the joint range
        {"goal": [np.nan, 0.0, 1.0]},
        {"init": [0.0, 0.0]},
        {"goal_q": [0.0, 2.0, 1.0]},
        {"goal": [0.5, 0.5, 1.5], "goal_q": [0.0, 0.0, 1.0]},
        {"target": [0.5, 0.5, 1.5]},
    ],
)
def test_bad_reset_options_raise_and_leave_state(options: dict[str, object]) -> None:
    env = make()
    env.step([0.01, 0.0, 0.2])
    before, goal = env.state, env.p_goal
    with pytest.raises(ValueError):
        env.reset(options=options)
    np.testing.assert_array_equal(env.state, before)
    np.testing.assert_array_equal(env.p_goal, goal)


# ------------------------------------------------------------------------------------------ episode end
def test_terminates_on_success() -> None:
    env = ReachBoomEnv()
    _, info = env.reset(seed=0, options={"init_q": [0.2, 0.1, 1.0], "goal_q": [0.2, 0.1, 1.0]})
    assert info["is_success"] and info["distance"] == 0.0
    _, reward, terminated, truncated, info = env.step([0.0, 0.0, 0.0])
    assert terminated and not truncated and info["is_success"] and reward == 0.0


def test_success_needs_slow_end_effector() -> None:
    env = ReachBoomEnv()
    env.reset(seed=0, options={"init_q": [0.2, 0.1, 1.0], "goal_q": [0.2, 0.1, 1.02]})
    env.step([0.0, 0.0, 0.5])
    _, _, terminated, _, info = env.step([0.0, 0.0, 0.5])  # 1 cm from the goal at 0.1 m/s
    speed = float(np.linalg.norm(jacobian(env.state[:3]) @ env.state[3:]))
    assert info["distance"] < 0.03 and speed == pytest.approx(0.1)
    assert not info["is_success"] and not terminated
    env.step([0.0, 0.0, -0.5])
    _, _, terminated, _, info = env.step([0.0, 0.0, -0.5])  # braked to rest on the goal
    assert info["distance"] < 1e-9 and info["is_success"] and terminated


def test_motor_plant_stops_hold_and_never_end_the_episode() -> None:
    env = make()
    for _ in range(3):
        _, reward, terminated, truncated, info = env.step([0.0, 0.0, -0.5])  # retract into the stop
        assert not (terminated or truncated or info["out_of_range"]) and info["violation"]
        np.testing.assert_array_equal(info["contact"], [0, 0, -1])
        assert info["contact"].dtype == np.int8 and env.state[2] == 0.05 and env.state[5] == 0.0
        assert reward == pytest.approx(-(info["cost_state"] + info["cost_input"]))  # no penalty factor
    _, _, _, _, info = env.step([0.0, 0.0, 0.0])  # resting on the stop is not contact
    np.testing.assert_array_equal(info["contact"], 0)
    assert not info["violation"]


def test_ideal_plant_terminates_on_leaving_joint_range_with_penalty() -> None:
    env = make(plant="ideal")
    _, reward, terminated, truncated, info = env.step([0.0, 0.0, -0.5])  # retract below d_min
    assert terminated and not truncated and info["out_of_range"] and info["violation"]
    assert info["constraints"]["lower_d3"] > 0
    base = -(info["cost_state"] + info["cost_input"])
    assert reward == pytest.approx(base * (1 + env.config.max_episode_steps))


def test_truncates_after_max_episode_steps() -> None:
    env = gym.make("ReachBoom-v0")
    env.reset(seed=0, options={"goal": [0.5, 0.5, 1.5]})
    for k in range(1, 201):
        _, _, terminated, truncated, _ = env.step(np.zeros(3))  # rests at the retracted start
        assert not terminated
        assert truncated == (k == 200)
    short = gym.make("ReachBoom-v0", max_episode_steps=5)
    short.reset(seed=0)
    assert [short.step(np.zeros(3))[3] for _ in range(5)] == [False] * 4 + [True]


# -------------------------------------------------------------------------------------------- rewards
def test_dense_and_sparse_rewards() -> None:
    dense = make(reward="dense")
    _, r, _, _, info = dense.step([0.075, 0.0, 0.25])
    assert r == pytest.approx(-info["distance"] - 0.01 / 3.0 * (1.0 + 0.25))
    sparse = make(reward="sparse")
    _, r, _, _, info = sparse.step([0.0, 0.0, 0.1])
    assert r == -1.0 and not info["is_success"]
    sparse.reset(options={"init_q": [0.2, 0.1, 1.0], "goal_q": [0.2, 0.1, 1.0]})
    assert sparse.step([0.0, 0.0, 0.0])[1] == 0.0


# ------------------------------------------------------------------------------- determinism, pickling
@pytest.mark.parametrize("env_id", ["ReachBoom-v0", "ReachBoomTorque-v0"])
def test_same_seed_same_rollout(env_id: str) -> None:
    steps = 150 if env_id == "ReachBoom-v0" else 25
    a = rollout(gym.make(env_id), seed=7, steps=steps)
    b = rollout(gym.make(env_id), seed=7, steps=steps)
    assert len(a) == len(b)
    for (oa, ra, ta, tra), (ob, rb, tb, trb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert (ra, ta, tra) == (rb, tb, trb)
    c = rollout(gym.make(env_id), seed=8, steps=1)
    assert not np.array_equal(a[0][0], c[0][0])  # another seed, another goal


def test_goals_follow_the_seed_across_episodes() -> None:
    env = ReachBoomEnv()
    first = [env.reset(seed=3)[0]] + [env.reset()[0] for _ in range(4)]
    again = [env.reset(seed=3)[0]] + [env.reset()[0] for _ in range(4)]
    np.testing.assert_array_equal(np.stack(first), np.stack(again))
    assert len({tuple(o[6:9]) for o in first}) == 5


@pytest.mark.parametrize("env_id", ["ReachBoom-v0", "ReachBoomTorque-v0", "ReachBoomGoal-v0"])
def test_pickling_mid_episode(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([0.01, -0.01, 0.2]) * (1 if env_id == "ReachBoom-v0" else 10))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        a = np.array([0.02, 0.01, 0.1])
        o1, r1, t1, tr1, _ = env.step(a)
        o2, r2, t2, tr2, _ = clone.step(a)
        if isinstance(o1, dict):
            o1, o2 = o1["observation"], o2["observation"]
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1, tr1) == (r2, t2, tr2)
    e2 = pickle.loads(pickle.dumps(env))
    o1, _ = env.reset()
    o2, _ = e2.reset()
    if isinstance(o1, dict):
        o1, o2 = o1["observation"], o2["observation"]
    np.testing.assert_array_equal(o1, o2)  # the generator is pickled too
