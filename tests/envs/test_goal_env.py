"""ReachBoomGoal-v0: Dict observation, batched compute_reward consistent with step, SB3 HER runs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from reachboom_gym.envs.goal import ReachBoomGoalEnv


def test_dict_observation_and_reward_consistency() -> None:
    env = gym.make("ReachBoomGoal-v0")
    obs, info = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs["achieved_goal"], obs["observation"][12:15])
    np.testing.assert_array_equal(obs["desired_goal"], obs["observation"][9:12])
    u = env.unwrapped
    for _ in range(5):
        obs, r, _, _, info = env.step(np.array([0.05, 0.05, 0.3]))
        assert r == u.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == -1.0


def test_compute_reward_batched_with_infos() -> None:
    env = ReachBoomGoalEnv(plant="ideal")
    a = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]], dtype=np.float32)
    d = np.array([[0.0, 0.0, 1.02], [0.0, 0.0, 1.5], [0.0, 0.0, 1.0]], dtype=np.float32)
    infos = np.array([{"out_of_range": False}, {"out_of_range": False}, {"out_of_range": True}], dtype=object)
    r = env.compute_reward(a, d, infos)
    np.testing.assert_array_equal(r, [0.0, -1.0, 0.0])
    np.testing.assert_array_equal(env.compute_reward(a, d, None), [0.0, -1.0, 0.0])
    oor = env.compute_reward(a[1], d[1], {"out_of_range": True})
    assert oor == -1.0 * (1 + env.config.max_episode_steps)
    motor = ReachBoomGoalEnv()  # the motor plant's stops end nothing: no out-of-range factor
    np.testing.assert_array_equal(motor.compute_reward(a, d, infos), [0.0, -1.0, 0.0])
    dense = ReachBoomGoalEnv(reward="dense")
    np.testing.assert_allclose(dense.compute_reward(a, d, None), [-0.02, -0.5, 0.0], atol=1e-6)
    with pytest.raises(ValueError):
        ReachBoomGoalEnv(reward="paper")


def test_leaving_range_penalty_in_step() -> None:
    env = gym.make("ReachBoomGoal-v0", plant="ideal")
    env.reset(seed=0)
    _, r, term, _, info = env.step(np.array([0.0, 0.0, -0.5]))
    assert term and info["out_of_range"] and r == -(1 + 200)
    motor = gym.make("ReachBoomGoal-v0")
    motor.reset(seed=0)
    _, r, term, _, info = motor.step(np.array([0.0, 0.0, -0.5]))
    assert not term and info["contact"][2] == -1 and r == -1.0


@pytest.mark.slow
def test_sb3_her_runs() -> None:
    import torch
    from gymnasium.wrappers import RescaleAction
    from stable_baselines3 import SAC, HerReplayBuffer

    torch.set_num_threads(1)
    # 32-step episodes (gym.make's TimeLimit): HER samples once an episode has ended.
    env = RescaleAction(gym.make("ReachBoomGoal-v0", max_episode_steps=32), np.float32(-1.0), np.float32(1.0))
    model = SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 2},
        learning_starts=64,
        batch_size=32,
        policy_kwargs={"net_arch": [16]},
        seed=0,
        verbose=0,
    )
    model.learn(96)
    assert model.num_timesteps == 96 and model.replay_buffer.size() > 0
