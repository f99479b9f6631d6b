"""RK4 substeps of the torque env: one step within 1e-4 of a fine reference; observations stay in bounds."""

from __future__ import annotations

import numpy as np
import pytest

from reachboom_gym.envs import ReachBoomEnv
from reachboom_gym.envs.vector import ReachBoomVectorEnv
from reachboom_gym.model import BoomParams, discrete_step
from tests.conftest import BUDGET


@pytest.mark.parametrize("model", ["lagrangian", "paper"])
@pytest.mark.parametrize("gravity", ["earth", "zero"])
def test_default_substeps_step_error_below_1e_4(model: str, gravity: str) -> None:
    env = ReachBoomEnv(dynamics=model, gravity=gravity)
    c, p = env.config, env.config.params
    assert c.substeps >= 4
    rng = np.random.default_rng(0)
    m = 2000 if BUDGET == "small" else 20000
    q = rng.uniform(p.q_min, p.q_max, (m, 3))
    qd = rng.uniform(-1, 1, (m, 3)) * np.asarray(p.qd_max)
    x = np.concatenate((q, qd), axis=1)
    u = rng.uniform(-1, 1, (m, 3)) * np.asarray(c.u_max)
    ref = discrete_step(x, u, c.dt, p, model, 512)
    err = np.abs(discrete_step(x, u, c.dt, p, model, c.substeps) - ref).max()
    assert err <= 1e-4
    coarse = np.abs(discrete_step(x, u, c.dt, p, model, 4) - ref).max()
    assert coarse > 1e-4  # why the default is not 4: the retracted boom's small inertia at full torque


@pytest.mark.parametrize("plant", ["motor", "ideal"])
@pytest.mark.parametrize("gravity", ["earth", "moon"])
def test_observations_stay_in_bounds_under_random_torques(gravity: str, plant: str) -> None:
    n = 64 if BUDGET == "small" else 256
    env = ReachBoomVectorEnv(n, dynamics="lagrangian", gravity=gravity, plant=plant)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    ends = contacts = 0
    for _ in range(60 if BUDGET == "small" else 200):
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        ends += int(np.count_nonzero(term))  # out-of-range (or success) ends; trunc is the time limit
        contacts += int(np.count_nonzero(info["contact"]))
    if plant == "ideal":
        assert ends > 0  # episodes did end out of range (the bounds were exercised)
    else:
        assert contacts > 0 and ends == 0  # the stops were hit and held


def test_accel_observations_stay_in_bounds_with_lenient_limits() -> None:
    env = ReachBoomVectorEnv(64, actuator_limits="lenient")
    env.action_space.seed(1)
    env.reset(seed=1)
    for _ in range(300):
        obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)


def test_params_override() -> None:
    p = BoomParams(ee_mass=0.2)
    env = ReachBoomEnv(dynamics="lagrangian", params=p, gravity="mars")
    assert env.config.params.ee_mass == 0.2 and env.config.params.gravity == pytest.approx(3.721)
