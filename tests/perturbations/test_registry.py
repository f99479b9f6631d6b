"""Every perturbation: level 0 is the nominal env bit for bit; levels > 0 change what they claim; seeding."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from reachboom_gym.config import OBS_SLICES
from reachboom_gym.model import forward_kinematics
from reachboom_gym.perturbations import PERTURBATIONS, get_perturbation, make_env, perturbation_names
from reachboom_gym.perturbations.wrappers import ENCODER_RESOLUTION_Q, ENCODER_RESOLUTION_QD

ACTIONS = np.random.default_rng(0).uniform(-0.2, 1, size=(60, 3)) * np.array([0.075, 0.075, 0.5])
KW = {"gravity": "mars"}


def _rollout(env: gym.Env, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed, options={"init_q": [0.1, -0.3, 0.6]})
    out, states = [obs], [env.unwrapped.state]
    for a in ACTIONS:
        obs, _, term, trunc, _ = env.step(a)
        out.append(obs)
        states.append(env.unwrapped.state)
        if term or trunc:
            break
    return np.asarray(out), np.asarray(states)


@pytest.mark.parametrize("name", perturbation_names())
def test_level_zero_is_nominal_and_default_levels_change_the_rollout(name: str) -> None:
    nominal, nominal_states = _rollout(gym.make("ReachBoom-v0", **KW))
    zero, _ = _rollout(make_env(name, 0.0, seed=5, **KW))
    np.testing.assert_array_equal(zero, nominal)
    p = get_perturbation(name)
    assert len(p.levels) == 3 and all(lv != 0 for lv in p.levels)
    for lv in p.levels:
        obs, states = _rollout(make_env(name, lv, seed=5, **KW))
        n = min(len(obs), len(nominal))
        assert not np.array_equal(obs[:n], nominal[:n]), (name, lv)


@pytest.mark.parametrize("name", perturbation_names())
def test_stress_levels_lie_beyond_the_envelope_and_are_explained(name: str) -> None:
    p = get_perturbation(name)
    assert p.stress_levels and min(p.stress_levels) > max(p.levels)
    assert all(p.check_level(lv) == lv for lv in p.stress_levels)
    assert len(p.envelope_note) > 20


def test_sensor_noise_has_the_claimed_std_and_leaves_the_true_state() -> None:
    level = 0.01
    env = make_env("sensor_noise", level, seed=0, **KW)
    obs, _ = env.reset(seed=0)
    dq, dqd = [], []
    for _ in range(150):
        obs, _, term, _, info = env.step(np.zeros(3))
        x = env.unwrapped.state
        dq.append(obs[OBS_SLICES["q"]] - x[:3])
        dqd.append(obs[OBS_SLICES["qd"]] - x[3:])
        # p_ee in the observation is consistent with the noisy q, the env's distance uses the truth
        np.testing.assert_allclose(
            obs[OBS_SLICES["p_ee"]], forward_kinematics(obs[OBS_SLICES["q"]]), atol=1e-5
        )
        np.testing.assert_allclose(info["p_ee"], forward_kinematics(x[:3]), atol=1e-12)
    np.testing.assert_allclose(np.std(dq, axis=0), level, rtol=0.2)
    np.testing.assert_allclose(np.std(dqd, axis=0), 10 * level, rtol=0.2)


def test_quantization_rounds_to_the_encoder_grid() -> None:
    level = 4.0
    env = make_env("quantization", level, **KW)
    env.reset(seed=1)
    res_q, res_qd = level * np.asarray(ENCODER_RESOLUTION_Q), level * np.asarray(ENCODER_RESOLUTION_QD)
    for a in ACTIONS[:30]:
        obs, *_ = env.step(a)
        x = env.unwrapped.state
        q, qd = obs[OBS_SLICES["q"]].astype(float), obs[OBS_SLICES["qd"]].astype(float)
        assert np.all(np.abs(q - x[:3]) <= res_q / 2 + 1e-6)
        assert np.all(np.abs(qd - x[3:]) <= res_qd / 2 + 1e-6)
        np.testing.assert_allclose(q / res_q, np.round(q / res_q), atol=1e-3)


def test_seeding_is_per_episode_and_order_free() -> None:
    a = make_env("sensor_noise", 0.003, seed=11, **KW)
    b = make_env("sensor_noise", 0.003, seed=11, **KW)
    c = make_env("sensor_noise", 0.003, seed=12, **KW)
    _rollout(a, seed=1)  # a ran another episode first: no matter
    ra, rb, rc = _rollout(a, seed=2)[0], _rollout(b, seed=2)[0], _rollout(c, seed=2)[0]
    np.testing.assert_array_equal(ra, rb)
    assert not np.array_equal(ra, rc)
    _, info = a.reset(seed=4)
    assert info["perturbation"] == {"name": "sensor_noise", "level": 0.003}


def test_plant_perturbations_keep_the_env_contract() -> None:
    for name in ("plant_model", "hysteresis", "push", "delay"):
        env = make_env(name, PERTURBATIONS[name].levels[-1], seed=0, **KW)
        assert env.unwrapped.backend.model == "accel" and env.unwrapped.backend.dt == 0.1
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.zeros(3))
        assert isinstance(info["backend"], dict)


def test_bad_names_and_levels_raise() -> None:
    with pytest.raises(ValueError, match="unknown perturbation"):
        make_env("wind", 1.0)
    with pytest.raises(ValueError, match=r"delay level must be an integer in \[0.0, 50.0\]"):
        make_env("delay", 1.5)
    with pytest.raises(ValueError, match="friction level"):
        make_env("friction", -0.1)
    with pytest.raises(ValueError, match="nominal cell has level 0"):
        make_env("nominal", 1.0)
    with pytest.raises(ValueError, match="builds the plant"):
        make_env("push", 0.01, backend=None)


def test_push_envelope_ends_below_the_brakeable_impulse_of_the_default_goal_region() -> None:
    """The push envelope is tied to the actuators: its top level is brakeable before any stop."""
    from reachboom_gym.config import ACTUATOR_LIMIT_PRESETS
    from reachboom_gym.envs.task import GoalRegion
    from reachboom_gym.model import BoomParams
    from reachboom_gym.perturbations.bounds import brakeable_impulse

    p, region = BoomParams(), GoalRegion()
    bound = brakeable_impulse(
        p, ACTUATOR_LIMIT_PRESETS["moderate"], region.q_low, region.q_high, (p.d_min, p.d_max)
    )
    push = get_perturbation("push")
    assert max(push.levels) <= bound < min(push.stress_levels)
    assert f"{bound:.4f} N*s" in push.envelope_note
