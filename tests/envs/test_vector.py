"""The native vector env equals N single envs step for step; make_vec's modes; autoreset; bad input."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers import TimeLimit

import reachboom_gym  # noqa: F401
from reachboom_gym.envs import ReachBoomEnv
from reachboom_gym.envs.vector import ReachBoomVectorEnv
from tests.conftest import BUDGET


def _compare(
    env_id: str, n: int, steps: int, seed: int, exact: bool = True, **kwargs: Any
) -> tuple[int, int]:
    """Step a vector env and n single envs with the same actions; assert equality.

    Returns (resets seen, steps with a stop in contact or a motor saturated).

    ``exact``: bit-equal (the accel model: same closed form, same order of operations); else equal to
    round-off (torque models: the single env's backend integrates in Python floats, the batch in numpy).
    """

    def same(a: Any, b: Any) -> None:
        if exact:
            np.testing.assert_array_equal(a, b)
        else:
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)

    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(venv.unwrapped, ReachBoomVectorEnv)
    if "max_episode_steps" in kwargs:  # gym.make keeps that for its TimeLimit: build the task directly
        singles = [TimeLimit(ReachBoomEnv(**kwargs), kwargs["max_episode_steps"]) for _ in range(n)]
    else:
        singles = [gym.make(env_id, **kwargs) for _ in range(n)]
    obs, info = venv.reset(seed=seed)
    for i, e in enumerate(singles):
        o, inf = e.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], o)
        np.testing.assert_array_equal(info["p_ee"][i], inf["p_ee"])
    rng = np.random.default_rng(seed)
    high = venv.single_action_space.high
    done = [False] * n
    resets = limited = 0
    for _ in range(steps):
        a = rng.uniform(-1.3, 1.3, (n, 3)) * high
        obs, rew, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:
                o, inf = e.reset()
                r, te, tr = 0.0, False, False
                resets += 1
            else:
                o, r, te, tr, inf = e.step(a[i])
            done[i] = te or tr
            same(obs[i], o)
            same(rew[i], r)
            assert (term[i], trunc[i]) == (te, tr)
            for key in ("clipped", "violation", "out_of_range", "is_success"):
                assert info[key][i] == inf[key], key
            np.testing.assert_array_equal(info["contact"][i], inf["contact"])
            assert info["contact"].dtype == inf["contact"].dtype == np.int8
            limited += bool(inf["contact"].any()) or inf["constraints"]["speed_demand_d3"] > 0
            for key in ("cost_state", "cost_input", "distance", "applied_action", "requested_action", "p_ee"):
                same(info[key][i], inf[key])
                assert info["_" + key][i]
            assert set(info["constraints"]) >= set(inf["constraints"])
            for name, value in inf["constraints"].items():
                same(info["constraints"][name][i], value)
    return resets, limited


def test_vector_equals_single_envs_accel_ideal() -> None:
    steps = 300 if BUDGET == "small" else 1500
    resets, _ = _compare("ReachBoom-v0", 6, steps, seed=11, plant="ideal")
    assert resets > 10  # episodes ended (out of range) and autoreset


def test_vector_equals_single_envs_accel_motor() -> None:
    # Random actions drive the joints into the stops and the boom into its speed cap; 80-step episodes (at
    # 50 steps the goal sampler, rejecting goals the capped boom cannot reach in time, can run out of rounds).
    steps = 300 if BUDGET == "small" else 1500
    resets, limited = _compare("ReachBoom-v0", 6, steps, seed=11, max_episode_steps=80)
    assert resets > 10 and limited > 100


@pytest.mark.parametrize("plant", ["motor", "ideal"])
def test_vector_equals_single_envs_torque(plant: str) -> None:
    steps = 60 if BUDGET == "small" else 300
    resets, limited = _compare("ReachBoomTorque-v0", 4, steps, seed=2, exact=False, plant=plant)
    assert (resets >= 1) if plant == "ideal" else limited > 10


def test_vector_equals_single_envs_short_episodes_dense() -> None:
    # 100-step episodes: only some of the box is reachable in 6 s, so goals are rejection sampled.
    resets, _ = _compare("ReachBoom-v0", 4, 240, seed=5, max_episode_steps=100, reward="dense", plant="ideal")
    assert resets >= 8


def test_metadata_and_spaces() -> None:
    venv = gym.make_vec("ReachBoom-v0", num_envs=5)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert venv.observation_space.shape == (5, 15) and venv.action_space.shape == (5, 3)
    assert venv.unwrapped.config == gym.make("ReachBoom-v0").unwrapped.config
    obs, _ = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    venv.close()


def test_make_vec_sync_mode() -> None:
    venv = gym.make_vec("ReachBoom-v0", num_envs=3, vectorization_mode="sync")
    obs, _ = venv.reset(seed=4)
    native = gym.make_vec("ReachBoom-v0", num_envs=3, vectorization_mode="vector_entry_point")
    nobs, _ = native.reset(seed=4)
    np.testing.assert_array_equal(obs, nobs)
    a = np.tile([0.01, 0.02, 0.3], (3, 1))
    o1, r1, t1, tr1, i1 = venv.step(a)
    o2, r2, t2, tr2, i2 = native.step(a)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    assert set(i2) >= {k for k in i1 if not k.startswith("_")}
    venv.close()


def test_truncation_and_autoreset() -> None:
    region = {"q_low": (0.0, 0.0, 0.3), "q_high": (0.01, 0.01, 0.31)}  # reachable in 1.9 s < 60 % of 4 s
    venv = ReachBoomVectorEnv(2, max_episode_steps=40, goal_region=region)
    venv.reset(seed=0)
    zero = np.zeros((2, 3))
    truncs = [venv.step(zero)[3].tolist() for _ in range(40)]
    assert truncs == [[False, False]] * 39 + [[True, True]]
    obs, rew, term, trunc, info = venv.step(np.full((2, 3), 0.05))  # the reset step ignores actions
    np.testing.assert_array_equal(rew, 0.0)
    assert not term.any() and not trunc.any()
    np.testing.assert_array_equal(info["applied_action"], 0.0)
    np.testing.assert_allclose(obs[:, :6], [[0, 0, 0.05, 0, 0, 0]] * 2, atol=1e-7)
    obs, *_ = venv.step(np.full((2, 3), 0.05))  # and the next step runs normally
    assert np.all(obs[:, 5] > 0)


def test_bad_actions_and_options_raise() -> None:
    venv = ReachBoomVectorEnv(3)
    venv.reset(seed=0)
    before = venv.state
    bad = np.zeros((3, 3))
    bad[1, 2] = np.nan
    for a in (bad, np.zeros((2, 3)), np.zeros(3)):
        with pytest.raises(ValueError):
            venv.step(a)
    np.testing.assert_array_equal(venv.state, before)
    with pytest.raises(ValueError):
        venv.reset(options={"goal": [[0.5, 0.5, 1.5]] * 2})
    with pytest.raises(ValueError):
        venv.reset(options={"goal": [0.0, 0.0, 3.0]})
    with pytest.raises(ValueError):
        venv.reset(seed=[1, 2])
    np.testing.assert_array_equal(venv.state, before)


def test_per_env_reset_options() -> None:
    venv = ReachBoomVectorEnv(2)
    goals = np.array([[0.5, 0.5, 1.5], [-0.01, -0.07, 0.95]])
    obs, _ = venv.reset(seed=0, options={"goal": goals, "init_q": [0.1, 0.0, 0.3]})
    np.testing.assert_allclose(obs[:, 9:12], goals, atol=1e-6)
    np.testing.assert_allclose(obs[:, 0:3], [[0.1, 0.0, 0.3]] * 2, atol=1e-7)


def test_seed_list() -> None:
    a = ReachBoomVectorEnv(3)
    b = ReachBoomVectorEnv(3)
    oa, _ = a.reset(seed=[7, 8, 9])
    ob, _ = b.reset(seed=7)
    np.testing.assert_array_equal(oa, ob)
