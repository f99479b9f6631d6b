"""Configuration shared by the env, the policies and the scripts (data only, frozen).

``EnvConfig`` is everything a policy's ``from_env`` may read: the dynamics model's name and
parameters, the actuator limits, the control period. During a rollout a policy sees observations
alone; the observation layout is fixed here (:data:`OBS_SLICES`) so policies can parse it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.model import BoomParams, check_model
from reachboom_gym.model.dynamics import TORQUE_MODELS

FloatArray = NDArray[np.float64]

#: The paper's §5.2 acceleration limits (rad/s^2, rad/s^2, m/s^2): shoulder limit per level, boom 0.5.
ACTUATOR_LIMIT_PRESETS: dict[str, tuple[float, float, float]] = {
    "strict": (0.025, 0.025, 0.5),
    "moderate": (0.075, 0.075, 0.5),
    "lenient": (0.25, 0.25, 0.5),
}

#: The paper's reach task (§5.1) and rock-grasp task (§6), Cartesian positions in m.
PAPER_REACH_INIT = (0.0, 0.0, 0.05)
PAPER_REACH_GOAL = (0.5, 0.5, 1.5)
ROCK_GRASP_INIT = (0.0, 0.0, 0.15)
ROCK_GRASP_GOAL = (-0.01, -0.07, 0.95)

#: Observation layout (float32 vector of 15): name -> slice. Units: rad, rad, m; rad/s, rad/s, m/s;
#: goal joints (rad, rad, m); goal and end-effector positions in the base frame, m.
OBS_SLICES: dict[str, slice] = {
    "q": slice(0, 3),
    "qd": slice(3, 6),
    "q_goal": slice(6, 9),
    "p_goal": slice(9, 12),
    "p_ee": slice(12, 15),
}
OBS_SIZE = 15


def split_observation(obs: ArrayLike) -> dict[str, FloatArray]:
    """Split observations (..., 15) into named float64 parts (see :data:`OBS_SLICES`)."""
    obs = np.asarray(obs, dtype=float)
    if obs.shape[-1:] != (OBS_SIZE,):
        raise ValueError(f"observation must have shape (..., {OBS_SIZE}), got {obs.shape}")
    return {k: obs[..., s] for k, s in OBS_SLICES.items()}


def resolve_actuator_limits(limits: Any, dynamics: str, params: BoomParams) -> tuple[float, float, float]:
    """Actuator limits |u_i| <= u_max_i as a triple, from a preset name or numbers.

    For ``accel`` the presets are the paper's (rad/s^2, rad/s^2, m/s^2); for the torque models the
    default ``None`` means ``params.torque_max`` (N*m, N*m, N), and numbers are taken as given.
    """
    check_model(dynamics)
    if limits is None:
        limits = "moderate" if dynamics == "accel" else tuple(params.torque_max)
    if isinstance(limits, str):
        if dynamics in TORQUE_MODELS:
            raise ValueError(
                f"actuator_limits preset {limits!r} is an acceleration limit; the {dynamics!r} model takes "
                "torque limits in N*m, N*m, N (numbers) or None for the XL430's"
            )
        try:
            return ACTUATOR_LIMIT_PRESETS[limits]
        except KeyError:
            raise ValueError(
                f"unknown actuator_limits {limits!r}; accepted: {sorted(ACTUATOR_LIMIT_PRESETS)} "
                "or 3 numbers > 0"
            ) from None
    arr = np.asarray(limits, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"actuator_limits must be 3 finite numbers > 0, got {limits!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class EnvConfig:
    """What defines a ReachBoom task. Built by the env from its keyword arguments.

    Attributes:
        dynamics: dynamics model name of the plant and of the action (``accel``/``paper``/``lagrangian``).
        plant: ``motor`` (default: joint speeds saturate at ``params.qd_saturation``, the joint ranges
            are hard stops, contact never ends an episode) or ``ideal`` (the paper's §5 plant: no speed
            cap, leaving the joint range ends the episode); see :mod:`reachboom_gym.model.plant`.
        params: boom parameters (gravity included).
        u_max: actuator limits (3,) in the action's units.
        dt: control period, s.
        substeps: RK4 substeps per control period.
        max_episode_steps: episode length in steps (time-outs are ``truncated``).
        goal_tolerance: success when the end-effector is within this distance of the goal, m ...
        speed_tolerance: ... and the end-effector speed is below this, m/s.
        reward: reward kind (``paper``: minus the paper's stage cost; ``dense``; ``sparse``; ``reach``).
        Q, R: the paper's stage-cost weights (6,) and (3,) (diagonals; authors' values).
    """

    dynamics: str = "accel"
    plant: str = "motor"
    params: BoomParams = field(default_factory=BoomParams)
    u_max: tuple[float, float, float] = ACTUATOR_LIMIT_PRESETS["moderate"]
    dt: float = 0.1
    substeps: int = 1
    max_episode_steps: int = 200
    goal_tolerance: float = 0.03
    speed_tolerance: float = 0.05
    reward: str = "paper"
    Q: tuple[float, ...] = (0.02, 0.02, 0.002, 0.002, 0.002, 0.0002)
    R: tuple[float, ...] = (0.1, 0.1, 0.001)

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with the given fields changed."""
        return replace(self, **changes)

    @property
    def u_max_array(self) -> FloatArray:
        """Actuator limits as an array (3,)."""
        return np.asarray(self.u_max, dtype=float)
