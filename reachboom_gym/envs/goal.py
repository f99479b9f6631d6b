"""ReachBoomGoal-v0: the goal-conditioned ReachBoom env (Dict observation, batched ``compute_reward``)."""

from __future__ import annotations

from typing import Any, SupportsFloat

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.config import OBS_SLICES
from reachboom_gym.envs.reach_boom import ReachBoomEnv

GOAL_REWARDS: tuple[str, ...] = ("sparse", "dense")


class ReachBoomGoalEnv(ReachBoomEnv):
    """ReachBoom with a goal-conditioned Dict observation, for hindsight experience replay (SB3 HER).

    ## Description

    The task, action space, dynamics, starting state, episode end and ``info`` of
    :class:`~reachboom_gym.envs.ReachBoomEnv` (see there), with the observation split for HER.

    ## Observation Space

    ``Dict`` of float32 boxes:

    | Key             | Shape | Value                                                   | Unit |
    |-----------------|-------|---------------------------------------------------------|------|
    | ``observation`` | (15,) | the ReachBoom observation (q, qd, q_goal, p_goal, p_ee)  | SI   |
    | ``achieved_goal`` | (3,) | end-effector position p_ee                             | m    |
    | ``desired_goal`` | (3,) | goal position p_goal                                    | m    |

    ## Rewards

    ``compute_reward(achieved_goal, desired_goal, info)`` (batched over leading axes; ``info`` a dict or
    an array/list of dicts) is the step reward, a function of the goals only:

    - ``sparse`` (default): -1 if |achieved - desired| > ``goal_tolerance`` else 0.
    - ``dense``: -|achieved - desired| (m).

    Under ``plant="ideal"``, where ``info["out_of_range"]`` (a joint left its range, the episode ends)
    the reward is multiplied by (1 + max_episode_steps), as in the base env; the default ``motor``
    plant's stops hold the joints, so nothing ends an episode early and there is no such factor.
    Success (``info["is_success"]``) additionally needs the end effector slow, as in the base env.

    ## Arguments

    Those of :class:`~reachboom_gym.envs.ReachBoomEnv`, with ``reward`` in ``sparse``/``dense``.

    ## Version History

    - v0: initial version.

    Example:
        >>> import gymnasium as gym
        >>> import reachboom_gym
        >>> env = gym.make("ReachBoomGoal-v0")
        >>> obs, info = env.reset(seed=0, options={"goal": [0.5, 0.5, 1.5]})
        >>> sorted(obs)
        ['achieved_goal', 'desired_goal', 'observation']
        >>> float(env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        -1.0
    """

    def __init__(self, *, reward: str = "sparse", **kwargs: Any) -> None:
        if reward not in GOAL_REWARDS:
            raise ValueError(
                f"ReachBoomGoal reward must be one of {list(GOAL_REWARDS)} (a function of the goals), "
                f"got {reward!r}"
            )
        super().__init__(reward=reward, **kwargs)
        base = self.observation_space
        assert isinstance(base, spaces.Box)
        ee = OBS_SLICES["p_ee"]
        goal_box = spaces.Box(base.low[ee], base.high[ee], dtype=np.float32)
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {"observation": base, "achieved_goal": goal_box, "desired_goal": goal_box}
        )
        self._dense = reward == "dense"

    @staticmethod
    def _split(obs: NDArray[np.float32]) -> dict[str, NDArray[np.float32]]:
        return {
            "observation": obs,
            "achieved_goal": obs[OBS_SLICES["p_ee"]].copy(),
            "desired_goal": obs[OBS_SLICES["p_goal"]].copy(),
        }

    def reset(  # type: ignore[override]
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:
        obs, info = super().reset(seed=seed, options=options)
        return self._split(obs), info

    def step(  # type: ignore[override]
        self, action: ArrayLike
    ) -> tuple[dict[str, NDArray[np.float32]], SupportsFloat, bool, bool, dict[str, Any]]:
        obs, _, terminated, truncated, info = super().step(action)
        d = self._split(obs)
        reward = float(self.compute_reward(d["achieved_goal"], d["desired_goal"], info))
        return d, reward, terminated, truncated, info

    def compute_reward(
        self, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any
    ) -> NDArray[np.float64]:
        """Rewards (...) for achieved and desired goals (..., 3) in m (see Rewards in the class docstring).

        Args:
            achieved_goal: end-effector positions (..., 3), m.
            desired_goal: goal positions (..., 3), m.
            info: the step's info dict, or an array/list of them matching the leading shape, or None
                (no out-of-range penalty; the ``motor`` plant never applies one).
        """
        a = np.asarray(achieved_goal)
        b = np.asarray(desired_goal)
        if a.shape[-1:] != (3,) or b.shape[-1:] != (3,):
            raise ValueError(f"goals must have shape (..., 3) in m, got {a.shape} and {b.shape}")
        dist = np.linalg.norm(a - b, axis=-1).astype(np.float64)
        reward = -dist if self._dense else -(dist > self.config.goal_tolerance).astype(np.float64)
        if self.config.plant != "ideal":
            return reward
        oor = _info_flags(info, "out_of_range", reward.shape)
        return np.where(oor, reward * (1.0 + self.config.max_episode_steps), reward)


def _info_flags(info: Any, key: str, shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """``info[key]`` as a bool array of ``shape`` from a dict, an array/list of dicts, or None."""
    if info is None:
        return np.zeros(shape, dtype=bool)
    if isinstance(info, dict):
        return np.broadcast_to(np.asarray(info.get(key, False), dtype=bool), shape)
    flat = [
        bool(i.get(key, False)) if isinstance(i, dict) else False
        for i in np.asarray(info, dtype=object).ravel()
    ]
    return np.asarray(flat, dtype=bool).reshape(shape)
