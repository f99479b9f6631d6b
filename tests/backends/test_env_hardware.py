"""The env on the Dynamixel backend (through the emulator): same rollouts as the simulator; MPC."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401 - registers the envs
from reachboom_gym.backends.dynamixel.backend import DynamixelBackend
from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.emulator import EmulatorProcess
from reachboom_gym.config import ROCK_GRASP_GOAL, ROCK_GRASP_INIT

pytestmark = pytest.mark.hardware

ROCK = {"init": ROCK_GRASP_INIT, "goal": ROCK_GRASP_GOAL}


def test_env_rollout_matches_the_simulator(
    emulator: EmulatorProcess, hw_config: DynamixelConfig, tmp_path: Path
) -> None:
    made: list[DynamixelBackend] = []

    def factory(cfg: object) -> DynamixelBackend:
        made.append(DynamixelBackend(hw_config, dt=0.1, port=emulator.port, log_path=tmp_path / "env.csv"))
        return made[0]

    hw = gym.make("ReachBoom-v0", backend=factory)
    sim = gym.make("ReachBoom-v0")
    ideal = gym.make("ReachBoom-v0", plant="ideal")
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(12, 3)) * np.array([0.075, 0.075, 0.5])
    # keep the boom inside its range and below the deployer's 0.17 m/s speed limit
    actions[:, 2] = np.abs(actions[:, 2]) * 0.2
    o_hw, i_hw = hw.reset(seed=1, options=ROCK)
    o_sim, i_sim = sim.reset(seed=1, options=ROCK)
    ideal.reset(seed=1, options=ROCK)
    assert o_hw.shape == o_sim.shape == (15,) and o_hw.dtype == np.float32
    assert np.allclose(o_hw, o_sim, atol=0.01)
    for a in actions:
        o_hw, r_hw, term_hw, trunc_hw, i_hw = hw.step(a)
        o_sim, r_sim, _, _, i_sim = sim.step(a)
        ideal.step(a)
        assert hw.observation_space.contains(o_hw)
        assert np.isfinite(r_hw) and set(i_sim) <= set(i_hw)
        assert {"timing", "loads", "hardware_error"} <= set(i_hw["backend"])
    assert o_hw[:3] == pytest.approx(o_sim[:3], abs=0.03)
    assert r_hw == pytest.approx(r_sim, rel=0.2, abs=0.05)
    # full boom acceleration: the hardware saturates at 0.17 m/s (the paper's Fig. 10), and so does the
    # default (motor) simulator; the paper's ideal plant runs ahead
    for _ in range(10):
        o_hw, *_ = hw.step(np.array([0.0, 0.0, 0.5]))
        o_sim, *_ = sim.step(np.array([0.0, 0.0, 0.5]))
        o_ideal, *_ = ideal.step(np.array([0.0, 0.0, 0.5]))
    assert o_hw[5] == pytest.approx(0.17, abs=0.01) and o_sim[5] == pytest.approx(0.1716, abs=1e-4)
    assert o_sim[2] == pytest.approx(o_hw[2], abs=0.03)
    assert o_ideal[5] > 0.5 and o_ideal[2] - o_hw[2] > 0.1
    hw.close()
    assert emulator.torque_enabled() == [0, 0, 0] and made[0].closed
    sim.close()


def test_sb3_check_env_on_hardware(hw_config: DynamixelConfig) -> None:
    """SB3's checker (spaces, reset/step types, from the default start d3 = 0.05 m) passes on the motors.

    Gymnasium's checker also demands bit-identical observations after ``reset(seed=123)`` twice, which
    no measured plant gives (the motors settle within a tick of the target, not on it).
    """
    import warnings

    from stable_baselines3.common.env_checker import check_env

    j = list(hw_config.joints)
    j[2] = type(j[2])(**{**j[2].__dict__, "position_min": 0.05})  # the env's default start
    cfg = hw_config.replace(joints=tuple(j))
    with EmulatorProcess(cfg) as emu:
        env = gym.make("ReachBoom-v0", backend=DynamixelBackend(cfg, port=emu.port))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            check_env(env.unwrapped, warn=True)
        env.close()
        assert emu.torque_enabled() == [0, 0, 0]


def test_env_rejects_a_backend_with_another_dt(emulator: EmulatorProcess, hw_config: DynamixelConfig) -> None:
    be = DynamixelBackend(hw_config, dt=0.2, port=emulator.port)
    with pytest.raises(ValueError, match="dt"):
        gym.make("ReachBoom-v0", backend=be)
    be.close()


@pytest.mark.slow
def test_mpc_closed_loop_reaches_the_rock(
    emulator: EmulatorProcess, hw_config: DynamixelConfig, tmp_path: Path
) -> None:
    from policies.mpc import MPCPolicy

    be = DynamixelBackend(hw_config, dt=0.1, port=emulator.port, log_path=tmp_path / "mpc.csv")
    env = gym.make("ReachBoom-v0", backend=be)
    policy = MPCPolicy.from_env(env)
    obs, info = env.reset(options=ROCK)
    policy.reset()
    success = False
    for _ in range(150):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            success = bool(info.get("is_success"))
            break
    env.close()
    assert success, f"MPC did not reach the rock: end-effector at {info['p_ee']}"
    assert np.linalg.norm(info["p_ee"] - np.asarray(ROCK_GRASP_GOAL)) < 0.03
    true = emulator.joint_state()[:3]
    assert true == pytest.approx(obs[:3], abs=0.01)  # the plant really is there
    assert emulator.torque_enabled() == [0, 0, 0]
