"""One policy interface, shaped like stable-baselines3's ``BasePolicy.predict``.

``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)`` takes one
observation (15,) or a batch (B, 15) (layout :data:`reachboom_gym.config.OBS_SLICES`), or the Dict
observation of ``ReachBoomGoal-v0`` (its ``observation`` entry holds the same 15 floats), resets the
per-environment memory of rows whose ``episode_start`` is True, calls the subclass's ``_predict`` on the
batch and clips to the actuator limits when asked. Subclasses implement ``_predict`` (and, if they keep
memory per environment, ``_reset_index``). So SB3's ``evaluate_policy`` and our evaluation harness run
PD, SCP and MPC exactly as they run SB3 models.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.config import OBS_SIZE, EnvConfig

FloatArray = NDArray[np.float64]


def env_config(env: Any) -> EnvConfig:
    """The :class:`EnvConfig` of an env (``env.unwrapped.config``), or of a VecEnv's first env."""
    if hasattr(env, "get_attr") and not hasattr(env, "unwrapped"):
        cfg = env.get_attr("config")[0]
    else:
        cfg = getattr(getattr(env, "unwrapped", env), "config", None)
    if not isinstance(cfg, EnvConfig):
        raise ValueError(f"from_env needs an env whose unwrapped.config is an EnvConfig, got {type(cfg)!r}")
    return cfg


def _triple(a: object) -> bool:
    return isinstance(a, np.ndarray) and a.shape == (3,)


def clip_speed_demand(
    u: FloatArray, qd: FloatArray, qd_max: FloatArray, dt: float, u_max: FloatArray
) -> FloatArray:
    """Accel-model commands u (B, 3) clipped so the speed each asks of a joint stays within the limit,
    |qd + u dt| <= qd_max (qd (B, 3) rad/s, rad/s, m/s; dt s), then to the actuator limits |u| <= u_max.

    One command (B = 1, a controller's call) is clipped in Python floats: the same IEEE operations as
    the array path (np.clip is minimum(maximum(u, lo), hi)) without its ~10 us of per-call overhead."""
    if u.shape == (1, 3) and qd.shape == (1, 3) and _triple(qd_max) and _triple(u_max):
        row, v, qm, um = u.tolist()[0], qd.tolist()[0], qd_max.tolist(), u_max.tolist()
        return np.array([[min(max(min(max(row[j], (-qm[j] - v[j]) / dt), (qm[j] - v[j]) / dt), -um[j]), um[j])
                          for j in range(3)]])  # fmt: skip
    return np.clip(np.clip(u, (-qd_max - qd) / dt, (qd_max - qd) / dt), -u_max, u_max)


def observation_array(observation: Any) -> FloatArray:
    """The 15-float observation(s) (..., 15) as float64 from an array or a goal env's Dict observation.

    ``ReachBoomGoal-v0`` observes ``{"observation": (..., 15), "achieved_goal": (..., 3), "desired_goal":
    (..., 3)}``; its ``observation`` entry is the whole ReachBoom observation, so that entry is returned.
    Raises ValueError for a mapping without an ``observation`` entry. Shapes are checked by the caller.
    """
    if isinstance(observation, Mapping):
        if "observation" not in observation:
            raise ValueError(
                f"a Dict observation needs an 'observation' entry (ReachBoomGoal-v0's), got keys "
                f"{sorted(observation)}"
            )
        observation = observation["observation"]
    return np.asarray(observation, dtype=float)


class BasePolicy(ABC):
    """Base of every ReachBoom policy.

    Args:
        u_max: actuator limits (3,) in the action's units (rad/s^2, rad/s^2, m/s^2 or N*m, N*m, N).
        clip: clip every action to [-u_max, u_max].
    """

    def __init__(self, u_max: ArrayLike, clip: bool = True) -> None:
        um = np.asarray(u_max, dtype=float).reshape(-1)
        if um.shape != (3,) or not np.all(np.isfinite(um)) or np.any(um <= 0):
            raise ValueError(f"u_max must be 3 finite numbers > 0, got {u_max!r}")
        self.u_max = um
        self.clip = bool(clip)

    @classmethod
    def from_env(cls, env: Any, **overrides: Any) -> BasePolicy:
        """A policy configured from ``env.unwrapped.config`` (model, params, limits, dt) and overrides."""
        raise NotImplementedError(f"{cls.__name__} does not implement from_env")

    def predict(
        self,
        observation: ArrayLike,
        state: Any = None,
        episode_start: ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[FloatArray, Any]:
        """Actions for one observation (15,) or a batch (B, 15).

        Args:
            observation: observations (layout ``OBS_SLICES``), or a ``ReachBoomGoal-v0`` Dict observation
                (see :func:`observation_array`).
            state: recurrent state (unused; returned as given).
            episode_start: (B,) booleans; rows that start an episode have their memory reset.
            deterministic: unused (every policy here is deterministic).

        Returns:
            (actions (3,) or (B, 3) float64 in the action's units, state).
        """
        obs = observation_array(observation)
        single = obs.ndim == 1
        batch = obs.reshape(1, -1) if single else obs
        if batch.ndim != 2 or batch.shape[1] != OBS_SIZE:
            raise ValueError(f"observation must have shape ({OBS_SIZE},) or (B, {OBS_SIZE}), got {obs.shape}")
        if not np.isfinite(batch).all():
            raise ValueError("observation must be finite (got NaN or inf)")
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.shape != (batch.shape[0],):
                raise ValueError(f"episode_start must have {batch.shape[0]} entries, got {starts.shape}")
            for i in np.flatnonzero(starts):
                self._reset_index(int(i))
        actions = np.asarray(self._predict(batch), dtype=float).reshape(batch.shape[0], 3)
        if self.clip:
            actions = np.clip(actions, -self.u_max, self.u_max)
        return (actions[0] if single else actions), state

    def reset(self) -> None:
        """Forget all per-environment memory (call at the start of new episodes)."""
        self._reset_all()

    @abstractmethod
    def _predict(self, obs: FloatArray) -> FloatArray:
        """Actions (B, 3) for observations (B, 15)."""

    def _reset_index(self, index: int) -> None:  # noqa: B027 - optional hook
        """Forget the memory of environment ``index`` (stateless policies: nothing)."""

    def _reset_all(self) -> None:  # noqa: B027 - optional hook
        """Forget all memory (stateless policies: nothing)."""
