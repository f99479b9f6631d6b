"""Every perturbation: level 0 is the nominal env bit for bit; levels > 0 change what they claim; seeding."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from reachboom_gym.backends import SimBackend
from reachboom_gym.config import OBS_SLICES
from reachboom_gym.model import BoomParams, forward_kinematics
from reachboom_gym.perturbations import (
    PERTURBATIONS,
    format_perturbations,
    get_perturbation,
    make_env,
    parse_perturbations,
    perturbation_names,
)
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
    with pytest.raises(ValueError, match="replaces the plant"):
        make_env("plant_model", 0.1, backend=SimBackend())
    with pytest.raises(ValueError, match="give the level"):
        make_env("delay")
    with pytest.raises(ValueError, match="goes with a single name"):
        make_env([("delay", 1)], 2)
    with pytest.raises(ValueError, match="given twice"):
        make_env([("delay", 1), ("delay", 2)])
    with pytest.raises(
        ValueError, match="'plant_model' and 'gravity_mismatch' both act at the 'plant' stage"
    ):
        make_env([("plant_model", 0.1), ("gravity_mismatch", 0.3)])
    with pytest.raises(ValueError, match="'boom' stage"):
        make_env({"hysteresis": 1.0, "hysteresis_encoder": 0.5})
    with pytest.raises(ValueError, match=r"push level must be a number in \[0.0, 1.0\]"):
        make_env([("delay", 1), ("push", 5.0)])
    with pytest.raises(ValueError, match=r"name, \(name, level\) pairs"):
        make_env([("delay",)])  # type: ignore[list-item]


# ----------------------------------------------------------------------------------------- composition
COMBO = [("sensor_noise", 0.003), ("push", 0.012), ("delay", 1.0), ("friction", 0.25)]


def test_composition_is_the_stage_order_whatever_the_list_order() -> None:
    a = make_env(COMBO, seed=4, **KW)
    b = make_env(list(reversed(COMBO)), seed=4, **KW)
    chain, x = [], a.unwrapped.backend
    while x is not None:
        chain.append(type(x).__name__)
        x = getattr(x, "inner", None)
    assert chain == ["DelayBackend", "PushBackend", "FrictionBackend", "SimBackend"]
    for seed in (0, 1):
        oa, sa = _rollout(a, seed)
        ob, sb = _rollout(b, seed)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(sa, sb)
    _, info = a.reset(seed=0)
    assert info["perturbation"]["name"] == "friction=0.25,push=0.012,delay=1,sensor_noise=0.003"
    assert [p["name"] for p in info["perturbation"]["parts"]] == ["friction", "push", "delay", "sensor_noise"]


def test_a_composed_plant_is_the_decorators_stacked_by_hand() -> None:
    """delay over friction over the simulator, built by make_env, is the hand-made stack step for step."""
    from reachboom_gym.perturbations import DelayBackend, FrictionBackend

    env = make_env([("friction", 0.25), ("delay", 2)], seed=0, **KW)
    cfg = env.unwrapped.config
    u, qd = np.asarray(cfg.u_max_array), np.asarray(cfg.params.qd_max)
    hand = gym.make(
        "ReachBoom-v0",
        backend=lambda c: DelayBackend(
            FrictionBackend(SimBackend(c.params, c.dynamics, c.dt), 0.25 * u / qd, 0.25 * u), 2
        ),
        **KW,
    )
    o1, s1 = _rollout(env)
    o2, s2 = _rollout(hand)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(s1, s2)
    # and each part acts: the stack differs from either perturbation alone
    for single in (("friction", 0.25), ("delay", 2)):
        alone = _rollout(make_env(*single, seed=0, **KW))[1]
        n = min(len(alone), len(s1))
        assert not np.array_equal(alone[:n], s1[:n]), single


def test_decorators_run_over_a_given_backend() -> None:
    given = SimBackend(BoomParams.with_gravity("mars"), "accel", 0.1)
    env = make_env([("delay", 1), ("deploy_rate", 2.0)], backend=given, **KW)
    assert env.unwrapped.backend.inner.inner is given
    env.reset(seed=0)
    for _ in range(40):
        env.step(np.array([0.0, 0.0, 0.5]))
    cap = env.unwrapped.config.params.qd_max[2] / 2.0
    assert env.unwrapped.state[5] == pytest.approx(cap)  # the deployer's cap over the given plant
    factory_env = make_env("push", 0.01, backend=lambda c: SimBackend(c.params, c.dynamics, c.dt), **KW)
    assert isinstance(factory_env.unwrapped.backend.inner, SimBackend)
    # with no perturbation the given backend is the env's, untouched
    assert make_env("delay", 0, backend=given, **KW).unwrapped.backend is given


def test_encoder_sensing_finds_the_hysteresis_beneath_other_parts() -> None:
    env = make_env([("hysteresis_encoder", 1.0), ("delay", 1)], seed=0, **KW)
    assert type(env.unwrapped.backend).__name__ == "DelayBackend"
    obs, _ = _rollout(env)
    # the reading is the band's centre, not the true (tip) length the env judges
    env.reset(seed=3)
    for _ in range(20):
        obs, *_ = env.step(np.array([0.0, 0.0, 0.3]))
    assert abs(float(obs[2]) - env.unwrapped.state[2]) > 0.01


def test_a_single_part_list_is_the_single_form() -> None:
    a, b = make_env("push", 0.012, seed=3, **KW), make_env([("push", 0.012), ("nominal", 0)], seed=3, **KW)
    np.testing.assert_array_equal(_rollout(a, 5)[1], _rollout(b, 5)[1])
    assert b.reset(seed=1)[1]["perturbation"] == {"name": "push", "level": 0.012}


def test_parse_perturbations_reads_the_command_line_syntax() -> None:
    pairs = parse_perturbations("delay=2, sensor_noise=0.003,param_mismatch=0.3")
    assert pairs == [("delay", 2.0), ("sensor_noise", 0.003), ("param_mismatch", 0.3)]
    assert parse_perturbations(format_perturbations(pairs)) == pairs
    for bad, needle in (
        ("delay", "name=level"),
        ("delay=x", "name=level"),
        ("delay=1,", "name=level"),
        ("wind=1", "unknown perturbation"),
        ("delay=0.5", "delay level"),
    ):
        with pytest.raises(ValueError, match=needle):
            parse_perturbations(bad)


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
