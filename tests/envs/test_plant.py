"""The env's plant: the default start is stable, stops hold, speed demand, the ideal plant as before,
and the torque env refuses goals it cannot hold."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from reachboom_gym.backends import SimBackend
from reachboom_gym.envs import ReachBoomEnv, ReachBoomGoalEnv
from reachboom_gym.envs.task import INFO_KEYS
from reachboom_gym.envs.vector import ReachBoomVectorEnv
from reachboom_gym.model import BoomParams, discrete_step, forward_kinematics, gravity_torque
from reachboom_gym.model.safety import is_holdable
from reachboom_gym.perturbations.backends import DelayBackend


def _first_step_terminations(env_id: str, **kwargs: object) -> int:
    env = gym.make(env_id, **kwargs)
    ended = 0
    for seed in range(200):
        env.reset(seed=seed)
        env.action_space.seed(seed)
        ended += bool(env.step(env.action_space.sample())[2])
    return ended


@pytest.mark.parametrize("env_id", ["ReachBoom-v0", "ReachBoomTorque-v0"])
def test_random_first_steps_never_terminate(env_id: str) -> None:
    assert _first_step_terminations(env_id) == 0
    assert _first_step_terminations(env_id, plant="ideal") > 50  # the paper's plant: about half end


def test_plant_argument() -> None:
    assert ReachBoomEnv().config.plant == "motor" and ReachBoomEnv().backend.plant == "motor"  # type: ignore[attr-defined]
    assert ReachBoomEnv(plant="ideal").backend.plant == "ideal"  # type: ignore[attr-defined]
    assert ReachBoomVectorEnv(2, plant="ideal").config.plant == "ideal"
    for bad in ("real", "Motor", 3):
        with pytest.raises(ValueError, match=r"accepted: \['motor', 'ideal'\]"):
            ReachBoomEnv(plant=bad)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="accepted"):
            ReachBoomVectorEnv(2, plant=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="plant"):
        ReachBoomEnv(backend=SimBackend(plant="ideal"))


@pytest.mark.parametrize("delay", [0, 1])
def test_heavier_plant_sagging_onto_the_stop_holds(delay: int) -> None:
    p = BoomParams(boom_density=3 * 0.12)

    def backend(config: object) -> object:
        sim = SimBackend(p, "lagrangian", 0.1, 12)
        return DelayBackend(sim, delay) if delay else sim

    env = ReachBoomEnv(dynamics="lagrangian", params=p, gravity="earth", backend=backend)  # type: ignore[arg-type]
    env.reset(seed=0)
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(np.zeros(3))  # gravity pulls the boom into d_min
        assert not (terminated or truncated or info["out_of_range"])
        np.testing.assert_array_equal(info["contact"], [0, 0, -1])
        np.testing.assert_array_equal(env.state, [0.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    ideal = ReachBoomEnv(dynamics="lagrangian", params=p, plant="ideal")
    ideal.reset(seed=0)
    assert ideal.step(np.zeros(3))[2]  # the paper's plant sags below d_min and ends the episode


def test_ideal_plant_is_the_old_step() -> None:
    """plant="ideal": the state is discrete_step's, leaving the range terminates with the penalty factor."""
    env = ReachBoomEnv(plant="ideal")
    rng = np.random.default_rng(0)
    env.reset(seed=3)
    ended = 0
    for _ in range(400):
        x0 = env.state
        a = rng.uniform(-1, 1, 3) * np.asarray(env.config.u_max)
        _, reward, terminated, _, info = env.step(a)
        np.testing.assert_array_equal(env.state, discrete_step(x0, a, 0.1, env.config.params))
        q = env.state[:3]
        oor = bool(
            np.any(q < np.asarray(env.config.params.q_min)) or np.any(q > np.asarray(env.config.params.q_max))
        )
        assert info["out_of_range"] == oor and (terminated or not oor)
        base = -(info["cost_state"] + info["cost_input"])
        assert reward == pytest.approx(base * (201 if oor else 1), rel=1e-12)
        np.testing.assert_array_equal(
            info["contact"], (q > env.config.params.q_max).astype(int) - (q < env.config.params.q_min)
        )
        assert info["constraints"]["speed_demand_d3"] == info["constraints"]["speed_d3"]
        if terminated:
            ended += 1
            env.reset()
    assert ended > 10


def test_speed_demand_accel() -> None:
    env = ReachBoomEnv()
    env.reset(seed=0, options={"init_q": [0.0, 0.0, 1.0]})
    vm = np.asarray(env.config.params.qd_max)
    for a in ([0.07, -0.07, 0.5], [0.07, -0.07, 0.5], [0.0, 0.0, -0.5], [0.07, 0.07, 0.5]):
        v = env.state[3:]
        _, _, _, _, info = env.step(a)
        want = np.abs(v + 0.1 * np.asarray(a)) / vm - 1.0
        got = [info["constraints"][f"speed_demand_{j}"] for j in ("theta1", "theta2", "d3")]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    # At the cap, asking for more is a violation although the measured speed is within qd_max.
    env.reset(seed=0, options={"init_q": [0.0, 0.0, 1.0]})
    for _ in range(4):
        _, _, _, _, info = env.step([0.0, 0.0, 0.5])
    assert info["constraints"]["speed_d3"] <= 1e-12 < info["constraints"]["speed_demand_d3"]
    assert info["violation"]
    _, _, _, _, info = env.step([0.0, 0.0, 0.0])  # coasting at the cap asks for nothing more
    assert info["constraints"]["speed_demand_d3"] <= 1e-12 and not info["violation"]


def test_speed_demand_torque_is_the_unsaturated_speed() -> None:
    env = ReachBoomEnv(dynamics="lagrangian")
    env.reset(seed=0, options={"init_q": [0.0, 0.0, 1.0]})
    c = env.config
    seen = False
    for _ in range(6):
        x0 = env.state
        u = np.array([0.0, 0.0, 55.0])
        _, _, _, _, info = env.step(u)
        free = discrete_step(x0, u, c.dt, c.params, "lagrangian", c.substeps)
        np.testing.assert_allclose(info["backend"]["qd_demand"], free[3:], rtol=1e-12, atol=1e-12)
        want = abs(free[5]) / c.params.qd_max[2] - 1.0
        assert info["constraints"]["speed_demand_d3"] == pytest.approx(want, rel=1e-10, abs=1e-12)
        seen |= want > 0
        assert env.state[5] <= c.params.qd_saturation[2]
    assert seen


def test_every_info_key_is_documented() -> None:
    doc = ReachBoomEnv.__doc__ or ""
    for key in INFO_KEYS:
        assert f"``{key}``" in doc, key
    assert set(ReachBoomEnv().reset(seed=0)[1]) == set(INFO_KEYS)
    for section in ("## Starting State", "## Episode End", "## Arguments"):
        assert section in doc
    assert "``plant``" in doc


# ------------------------------------------------------------------------------- holdable goals (torque)
def test_torque_env_refuses_goals_it_cannot_hold() -> None:
    env = ReachBoomEnv(dynamics="lagrangian")
    env.reset(seed=0)
    before, goal = env.state, env.p_goal
    q = np.array([0.0, -1.2, 1.8])  # a long boom near the horizontal: theta2 needs 3.49 N*m
    assert not is_holdable(q, env.config.params, env.config.u_max, bending=False)
    need = abs(gravity_torque(q, env.config.params)[1])
    with pytest.raises(ValueError, match=r"theta2 needs .* N\*m .* beyond its limit 1\.5 N\*m") as err:
        env.reset(options={"goal_q": q})
    assert f"{need:.3g}" in str(err.value)
    with pytest.raises(ValueError, match="cannot be held"):
        env.reset(options={"goal": forward_kinematics(q).tolist()})
    np.testing.assert_array_equal(env.state, before)
    np.testing.assert_array_equal(env.p_goal, goal)
    venv = ReachBoomVectorEnv(2, dynamics="lagrangian")
    with pytest.raises(ValueError, match="cannot be held"):
        venv.reset(seed=0, options={"goal_q": np.stack((np.array([0.0, 0.0, 1.0]), q))})
    ReachBoomEnv().reset(options={"goal_q": q})  # the accel model holds anything in range
    mars = ReachBoomEnv(dynamics="lagrangian", gravity="mars")
    mars.reset(options={"goal_q": q})  # 3.49 N*m on Earth is 3.49 * 3.721 / 9.81 = 1.32 N*m on Mars


def test_torque_env_samples_only_holdable_goals() -> None:
    env = ReachBoomEnv(dynamics="lagrangian")
    goals = [env.reset(seed=s)[0][6:9] for s in range(100)]
    ok = is_holdable(np.asarray(goals, dtype=float), env.config.params, env.config.u_max, bending=False)
    assert ok.all()


def test_goal_env_under_both_plants() -> None:
    for plant in ("motor", "ideal"):
        env = ReachBoomGoalEnv(plant=plant)
        env.reset(seed=0)
        _, r, term, _, info = env.step(np.array([0.0, 0.0, -0.5]))
        assert term == (plant == "ideal") and info["contact"][2] == -1
