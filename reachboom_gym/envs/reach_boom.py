"""ReachBoom-v0 / ReachBoomTorque-v0: reach a goal with ReachBot's RRP extendable boom."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.backends import Backend
from reachboom_gym.config import OBS_SIZE, EnvConfig
from reachboom_gym.envs import task
from reachboom_gym.envs.task import BackendSpec, GoalRegion
from reachboom_gym.envs.terms import FLOAT_OPS, TaskConstants, step_terms
from reachboom_gym.model import BoomParams, forward_kinematics

FloatArray = NDArray[np.float64]


def action_high(config: EnvConfig) -> NDArray[np.float32]:
    """Upper action bound (3,) float32: the largest float32 values not above ``config.u_max``.

    Rounding down keeps every action in the space within the float64 limits, so sampling the space never
    counts as clipping.
    """
    u = np.asarray(config.u_max, dtype=np.float64)
    hi = u.astype(np.float32)
    return np.where(hi.astype(np.float64) > u, np.nextafter(hi, np.float32(0)), hi).astype(np.float32)


def make_spaces(config: EnvConfig) -> tuple[spaces.Box, spaces.Box]:
    """Action space (3,) and observation space (15,) of one env (see the ReachBoomEnv docstring)."""
    p = config.params
    high = action_high(config)
    action_space = spaces.Box(-high, high, dtype=np.float32)
    qlo, qhi, vmax = task.state_bounds(config)
    reach = max(abs(float(qlo[2])), float(qhi[2]))
    low = np.concatenate((qlo, -vmax, p.q_min, np.full(3, -p.d_max), np.full(3, -reach)))
    hi = np.concatenate((qhi, vmax, p.q_max, np.full(3, p.d_max), np.full(3, reach)))
    observation_space = spaces.Box(low.astype(np.float32), hi.astype(np.float32), dtype=np.float32)
    assert observation_space.shape == (OBS_SIZE,)
    return action_space, observation_space


class ReachBoomEnv(gym.Env[NDArray[np.float32], NDArray[np.float64]]):
    """Reach a goal point with the end effector of ReachBot's extendable boom (an RRP arm).

    ## Description

    ReachBot's arm is a two-axis gimbal (theta1 about z1 = [1, 0, 1]/sqrt(2), theta2 about the carried
    y axis) holding a deployable boom of length d3 (Chen et al., "Robust and Safe Trajectory Planning
    for an Extendable Boom Manipulator", §3). Starting retracted at [0, 0, 0.05] m, the end effector
    must reach a goal point and stop there. ``ReachBoom-v0`` uses the paper's §5 acceleration model
    (the action is the joint acceleration, integrated exactly), ``dt = 0.1`` s and the paper's
    "moderate" limits; ``ReachBoomTorque-v0`` commands joint torques and the boom force of the
    ``lagrangian`` model (gravity, Coriolis and armature included) within the XL430 limits. The physics
    runs in a backend (simulator or Dynamixel hardware) that the env is handed and never inspects.

    The default plant (``plant="motor"``) moves as the XL430s in velocity mode can: joint speeds
    saturate at ``params.qd_saturation`` (6.39 rad/s on the gimbals, 0.17 m/s on the deployer; a joint
    that reaches its cap mid-period coasts at it) and the joint ranges are hard stops (the position is
    held, the velocity into the stop removed, the contact reported in ``info["contact"]``); a contact
    never ends an episode. ``plant="ideal"`` is the paper's §5 plant: q̈ = u (or the torque model)
    without a speed cap, and leaving the joint range ends the episode (the paper reproduction uses
    it). See :mod:`reachboom_gym.model.plant`.

    ## Action Space

    ``Box(-u_max, u_max, (3,), float32)``, physical units, one value per joint held for ``dt`` s:

    | Num | Action | accel model (ReachBoom-v0) | torque models (ReachBoomTorque-v0) |
    |-----|-------------------|-------------------------------|------------------------------------|
    | 0   | shoulder theta1   | acceleration, rad/s^2 (0.075) | torque, N*m (1.5)                  |
    | 1   | shoulder theta2   | acceleration, rad/s^2 (0.075) | torque, N*m (1.5)                  |
    | 2   | boom d3           | acceleration, m/s^2 (0.5)     | force, N (55.8)                    |

    Actions outside the box are clipped to it; ``info`` records both and flags the clip. NaN/inf or a
    wrong shape raises ``ValueError`` and leaves the state untouched. The space is not normalized
    (checkers warn about that); RL code wraps the env in ``gymnasium.wrappers.RescaleAction`` (pass
    ``np.float32(-1), np.float32(1)``: Python floats make Gymnasium warn about float64 bounds).

    ## Observation Space

    ``Box(float32, (15,))`` (layout :data:`reachboom_gym.config.OBS_SLICES`); positions in the base frame
    (z up, against gravity):

    | Num   | Observation                              | Min                | Max               | Unit       |
    |-------|------------------------------------------|--------------------|-------------------|------------|
    | 0-2   | joints q = theta1, theta2, d3            | joint range - m    | joint range + m   | rad, rad, m|
    | 3-5   | joint rates qd                           | -v_b               | v_b               | rad/s, m/s |
    | 6-8   | goal joints q_goal                       | joint range        | joint range       | rad, rad, m|
    | 9-11  | goal position p_goal                     | -d_max             | d_max             | m          |
    | 12-14 | end-effector position p_ee               | -(d_max + m)       | d_max + m         | m          |

    The joint range is theta1 in [-pi, pi], theta2 in [-pi/2, pi/2], d3 in [0.05, 2.0] m; m is a
    margin covering the one step an ``ideal``-plant episode can end outside it (the ``motor`` plant's
    stops keep q inside), and v_b a conservative speed bound (:func:`task.state_bounds`; the float32
    action bounds are u_max rounded down).

    ## Rewards

    With e = x - [q_goal, 0, 0, 0] and u the applied action:

    - ``paper`` (default): r = -(e^T Q e + u^T R u), the paper's stage cost with Q = 2 diag(0.01, 0.01,
      0.001, 0.001, 0.001, 0.0001) and R = diag(0.1, 0.1, 0.001) (``config.Q``, ``config.R``).
    - ``dense``: r = -|p_ee - p_goal| - 0.01 * mean_i (u_i / u_max_i)^2 (m and a small effort term).
    - ``sparse``: r = 0 on success, else -1.
    - ``reach``: ``dense`` plus 10 on the success step (:data:`~reachboom_gym.envs.terms.REACH_BONUS`):
      the success test (near *and* slow) in the reward, so braking pays; the RL baselines train on it.

    Scales per step (the start is 0.25-1.8 m from the sampled goals): ``paper`` -0.06 at the start to
    ~ -1e-5 at the goal (input cost <= 1.4e-3; small beside SAC's entropy term), ``dense`` -1.8 to 0
    (effort <= 0.01), ``sparse`` -1 or 0, ``reach`` as ``dense`` and +10 once.

    Under ``plant="ideal"``, on the step that leaves the joint range the reward is multiplied by
    (1 + max_episode_steps), so ending an episode early never beats staying: it costs as if that step
    repeated for a whole episode. The ``motor`` plant ends nothing early and has no such factor.

    ## Starting State

    At rest, retracted: q = [0, 0, 0.05] (p_ee = [0, 0, 0.05] m), or ``options["init"]`` (xyz, m, IK
    inside) / ``options["init_q"]`` (joints). The retracted start sits on the boom's lower stop d_min:
    under the ``motor`` plant a first action that retracts (or gravity, on the torque models) presses
    the boom into the stop, which holds it, so no first action ends the episode; under ``ideal`` about
    half of all random first actions leave the range. The goal is ``options["goal"]`` /
    ``options["goal_q"]`` or sampled (seeded) from the goal region
    (:class:`~reachboom_gym.envs.task.GoalRegion`): q_goal uniform in theta1 in [-1, 1] rad, theta2 in
    [-1.2, 0.6] rad, d3 in [0.3, 1.8] m, kept if every joint can get there from rest and stop within
    60 % of the episode under the moderate limits and the joint speed limits, and (torque models)
    gravity there needs at most 70 % of each actuator limit to hold. Unreachable or out-of-range
    options, and on the torque models a goal whose holding torque |G_j(q_goal)| exceeds an actuator
    limit (the XL430 stall torque; :func:`~reachboom_gym.model.safety.is_holdable`), raise ``ValueError``
    naming the joint, the torque needed and the limit, and leave the env as it was.

    ## Episode End

    - Termination: success (|p_ee - p_goal| <= ``goal_tolerance`` (0.03 m) and end-effector speed <=
      ``speed_tolerance`` (0.05 m/s)); under ``plant="ideal"`` also a joint leaving its range. A joint
      stop in contact (``motor``) never terminates: it is reported in ``info`` and counts as a
      violation.
    - Truncation: ``max_episode_steps`` (200 steps = 20 s) through Gymnasium's ``TimeLimit``.

    ## Info

    Every ``step`` (and ``reset``, with zero actions) returns:

    | Key                | Value                                                                 |
    |--------------------|-----------------------------------------------------------------------|
    | ``applied_action`` | (3,) float64, the action the plant received (clipped)                 |
    | ``requested_action`` | (3,) float64, the action passed to ``step``                         |
    | ``clipped``        | bool, the request exceeded the limits                                 |
    | ``constraints``    | dict name -> float, g <= 0 is safe (:data:`task.CONSTRAINT_NAMES`):   |
    |                    | ``action_<j>`` |u|/u_max - 1 (applied), ``lower_<j>`` q_min - q,       |
    |                    | ``upper_<j>`` q - q_max, ``speed_<j>`` |qd|/qd_max - 1,                |
    |                    | ``speed_demand_<j>`` |qd_demand|/qd_max - 1: the speed the command     |
    |                    | asks for (accel: qd + u dt from the speed before the step; torque:    |
    |                    | the unsaturated speed the simulator reports, else the measured one)   |
    | ``violation``      | bool, some constraint value > 0, or a stop in contact                 |
    | ``out_of_range``   | bool, a joint is beyond its range (``ideal``: the episode terminates) |
    | ``cost_state``     | float, e^T Q e                                                        |
    | ``cost_input``     | float, u^T R u                                                        |
    | ``p_ee``           | (3,) float64, end-effector position, m                                |
    | ``distance``       | float, |p_ee - p_goal|, m                                              |
    | ``is_success``     | bool, the success condition above                                     |
    | ``contact``        | (3,) int8, -1/+1 where the lower/upper joint stop acted this step     |
    |                    | (``motor`` simulator: it held the joint or removed a velocity into    |
    |                    | it; resting on a stop is 0), else 0; from a backend that reports none |
    |                    | it is read off the state (-1/+1 below/above the range)                |
    | ``backend``        | dict, what the backend reported for this step (the simulator:        |
    |                    | ``contact``, and ``qd_demand`` for the torque models)                 |

    ## Arguments

    ``gym.make("ReachBoom-v0", dynamics="accel", plant="motor", gravity=None, actuator_limits=None,
    dt=0.1, substeps=None, max_episode_steps=200, goal_region=None, goal_tolerance=0.03,
    speed_tolerance=0.05, reward="paper", params=None, backend=None, render_mode=None)``

    - ``dynamics``: ``"accel"``, ``"paper"`` or ``"lagrangian"``.
    - ``plant``: ``"motor"`` (default: speed saturation at ``params.qd_saturation``, hard joint stops,
      contact never ends an episode) or ``"ideal"`` (the paper's §5 plant: no cap, leaving the range
      ends the episode). Anything else raises ``ValueError`` naming the accepted values. It sets the
      default simulator's plant and the episode-end rule; a backend that declares another ``plant``
      raises ``ValueError``.
    - ``gravity``: preset (``"earth"``, ``"mars"``, ``"moon"``, ``"zero"``) or m/s^2; None keeps
      ``params.gravity`` (Earth).
    - ``actuator_limits``: ``"strict"``/``"moderate"``/``"lenient"`` (accel model: 0.025/0.075/0.25
      rad/s^2 on the shoulders, 0.5 m/s^2 on the boom) or 3 numbers in the action's units; None:
      moderate (accel) or ``params.torque_max`` (torque models).
    - ``dt`` (s), ``substeps`` (RK4 per step; None: 1 for accel (exact), 12 per 0.1 s for the torque
      models, which keeps one step's error <= 1e-4; :func:`task.default_substeps`).
    - ``max_episode_steps``: the episode length the task is built for (goal reachability, the
      out-of-range rule). ``gym.make`` consumes a ``max_episode_steps`` argument itself for its
      ``TimeLimit`` (Gymnasium behaviour; ``make_vec``'s ``sync`` mode goes through ``gym.make``), so
      there the env keeps the registered 200; construct the class (in a ``TimeLimit``) or use the native
      vector env to change both.
    - ``goal_region``: :class:`~reachboom_gym.envs.task.GoalRegion` or a dict of its fields.
    - ``goal_tolerance`` (m), ``speed_tolerance`` (m/s), ``reward`` (``paper``/``dense``/``sparse``/
      ``reach``).
    - ``params``: :class:`~reachboom_gym.model.BoomParams` of the task (and default simulator;
      ``qd_saturation`` is what the ``motor`` plant's joints can do, ``qd_max`` the safety limit).
    - ``backend``: None (a ``SimBackend`` from the config), a ``Backend``, or ``factory(config) ->
      Backend``. Its ``dt`` and ``model`` must match the config (``ValueError``); ``close()`` closes it.

    ``env.unwrapped.config`` is the resulting :class:`~reachboom_gym.config.EnvConfig`.

    ## Version History

    - v0: initial version; the ``motor`` plant (speed saturation, hard stops, ``contact`` and
      ``speed_demand``) became the default, the paper's plant is ``plant="ideal"``.

    Example:
        >>> import gymnasium as gym
        >>> import reachboom_gym
        >>> env = gym.make("ReachBoom-v0")
        >>> obs, info = env.reset(seed=0, options={"goal": [0.5, 0.5, 1.5]})
        >>> obs.shape, obs.dtype
        ((15,), dtype('float32'))
        >>> obs, reward, terminated, truncated, info = env.step([0.1, 0.0, 0.6])
        >>> info["clipped"], info["applied_action"].tolist()
        (True, [0.075, 0.0, 0.5])
        >>> round(float(info["p_ee"][2]), 4)
        0.0525
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        *,
        dynamics: str = "accel",
        plant: str = "motor",
        gravity: str | float | None = None,
        actuator_limits: str | ArrayLike | None = None,
        dt: float = 0.1,
        substeps: int | None = None,
        max_episode_steps: int = 200,
        goal_region: GoalRegion | Mapping[str, Any] | None = None,
        goal_tolerance: float = 0.03,
        speed_tolerance: float = 0.05,
        reward: str = "paper",
        params: BoomParams | None = None,
        backend: BackendSpec = None,
        render_mode: str | None = None,
    ) -> None:
        self.config: EnvConfig = task.build_config(
            dynamics=dynamics,
            plant=plant,
            gravity=gravity,
            actuator_limits=actuator_limits,
            dt=dt,
            substeps=substeps,
            max_episode_steps=max_episode_steps,
            goal_tolerance=goal_tolerance,
            speed_tolerance=speed_tolerance,
            reward=reward,
            params=params,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}; accepted: {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.config.dt))}
        self.goal_region: GoalRegion = task.resolve_goal_region(goal_region, self.config.params)
        self.backend: Backend = task.make_backend(backend, self.config)
        self._setup_constants()
        self._setup_spaces()
        self._q_start = task.start_joints(self.config.params)
        self._goal = [0.0] * 6  # q_goal (3) and p_goal (3), floats
        self._x = [0.0] * 6
        self._trail: list[tuple[float, float, float]] = []
        self._renderer: Any = None
        self._sampler = task.GoalSampler(1, self.config, self.goal_region)
        self._start_ok = task.always_accepted(self._q_start, self.config, self.goal_region)
        self._row0 = np.zeros(1, dtype=np.intp)
        self._has_reset = False

    # ----------------------------------------------------------------------------------------- setup
    def _setup_constants(self) -> None:
        c = self.config
        self._k = TaskConstants.of(c)
        self._umax = self._k.u_max
        self._qmin, self._qmax = self._k.q_min, self._k.q_max
        self._dt = c.dt
        self._accel = c.dynamics == "accel"

    def _setup_spaces(self) -> None:
        self.action_space, self.observation_space = make_spaces(self.config)  # type: ignore[assignment]

    # ----------------------------------------------------------------------------------------- reset
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode (see the class docstring: Starting State); returns (obs (15,), info)."""
        opts = task.check_options(options)
        params = self.config.params
        q_init = task.joints_from_option(opts, "init", "init_q", params)
        q_goal = task.joints_from_option(opts, "goal", "goal_q", params)
        if q_goal is not None:
            task.check_holdable_goal(q_goal, self.config)
        super().reset(seed=seed)
        q0 = self._q_start if q_init is None else q_init
        if q_goal is None:
            if not self._sampler.rngs or self._sampler.rngs[0] is not self.np_random:
                self._sampler.set_rngs([self.np_random])
            goal = self._sampler.sample(self._row0, q0[None], None if q_init is not None else self._start_ok)[
                0
            ]
        else:
            goal = np.concatenate((q_goal, forward_kinematics(q_goal)))
        x = self.backend.reset(np.concatenate((q0, np.zeros(3))))
        self._goal = goal.tolist()
        self._x = np.asarray(x, dtype=np.float64).tolist()
        self._has_reset = True
        obs, info = self._observe_reset()
        self._trail = [tuple(info["p_ee"].tolist())] if self.render_mode is not None else []
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _observe_reset(self) -> tuple[NDArray[np.float32], dict[str, Any]]:
        zero = np.zeros(3)
        x = self._x
        contact = np.zeros(3, np.int8) if self.config.plant == "motor" else self._contact_of(x)
        obs, _, _, info = self._evaluate(x, zero, zero, (0.0, 0.0, 0.0), x[3:], contact, False, {})
        return obs, info

    def _contact_of(self, x: list[float]) -> NDArray[np.int8]:
        """Contact (3,) int8 read off a state: -1/+1 where a joint is below/above its range, else 0.

        For backends that report none (hardware, plants without stops); the ``motor`` simulator reports
        the stops' action itself (``info["backend"]["contact"]``).
        """
        (l0, l1, l2), (h0, h1, h2) = self._qmin, self._qmax
        q0, q1, q2 = x[0], x[1], x[2]
        return np.array(((q0 > h0) - (q0 < l0), (q1 > h1) - (q1 < l1), (q2 > h2) - (q2 < l2)), dtype=np.int8)

    # ------------------------------------------------------------------------------------------ step
    def step(
        self, action: ArrayLike
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply ``action`` (3,) for ``dt`` s; returns (obs, reward, terminated, truncated=False, info)."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (3,):
            raise ValueError(f"action must have shape (3,) (theta1, theta2, d3), got shape {a.shape}")
        r0, r1, r2 = a.tolist()
        if not (r0 - r0 == 0.0 and r1 - r1 == 0.0 and r2 - r2 == 0.0):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        if not self._has_reset:
            raise gym.error.ResetNeeded("call reset() before step()")
        m0, m1, m2 = self._umax
        c0 = m0 if r0 > m0 else (-m0 if r0 < -m0 else r0)
        c1 = m1 if r1 > m1 else (-m1 if r1 < -m1 else r1)
        c2 = m2 if r2 > m2 else (-m2 if r2 < -m2 else r2)
        clipped = c0 != r0 or c1 != r1 or c2 != r2
        applied = np.array((c0, c1, c2))
        prev = self._x
        x, binfo = self.backend.step(applied)
        xl = np.asarray(x, dtype=np.float64).tolist()
        if len(xl) != 6:
            raise ValueError(f"the backend returned a state of shape {np.shape(x)}, expected (6,)")
        self._x = xl
        contact = binfo.get("contact")
        if contact is None:
            contact = self._contact_of(xl)
        if self._accel:  # what the command asks of the joint speeds: qd + u dt
            dt = self._dt
            demand: Any = (prev[3] + dt * c0, prev[4] + dt * c1, prev[5] + dt * c2)
        else:  # the simulator's unsaturated speeds, else the measured ones
            demand = binfo.get("qd_demand")
            demand = xl[3:] if demand is None else demand.tolist()
        obs, reward, terminated, info = self._evaluate(
            xl, applied, a.copy() if a is action else a, (c0, c1, c2), demand, contact, clipped, binfo
        )
        if self.render_mode is not None:
            self._trail.append(tuple(info["p_ee"].tolist()))
            if self.render_mode == "human":
                self.render()
        return obs, reward, terminated, False, info

    def _evaluate(
        self,
        xl: list[float],
        applied: FloatArray,
        requested: FloatArray,
        u: tuple[float, float, float],
        demand: Any,
        contact: NDArray[np.int8],
        clipped: bool,
        binfo: dict[str, Any],
    ) -> tuple[NDArray[np.float32], float, bool, dict[str, Any]]:
        """Observation, reward, termination and info of state ``xl`` after the applied action ``u``.

        The terms come from :func:`reachboom_gym.envs.terms.step_terms` on Python floats (the vector
        env runs the same function on rows).
        """
        p, distance, success, cost_state, cost_input, cons, out_of_range, violation, reward, terminated = (
            step_terms(
                xl,
                self._goal,
                u,
                demand,
                any(contact.tolist()),
                self._k,
                FLOAT_OPS,
            )
        )
        q0, q1, q2, v0, v1, v2 = xl
        g0, g1, g2, gx, gy, gz = self._goal
        px, py, pz = p
        obs = np.array((q0, q1, q2, v0, v1, v2, g0, g1, g2, gx, gy, gz, px, py, pz), dtype=np.float32)
        info = {
            "applied_action": applied,
            "requested_action": requested,
            "clipped": clipped,
            "constraints": cons,
            "violation": violation,
            "out_of_range": out_of_range,
            "cost_state": cost_state,
            "cost_input": cost_input,
            "p_ee": np.array(p),
            "distance": distance,
            "is_success": success,
            "contact": contact,
            "backend": binfo,
        }
        return obs, reward, terminated, info

    # ------------------------------------------------------------------------------------ properties
    @property
    def state(self) -> FloatArray:
        """Joint state x (6,) [rad, rad, m, rad/s, rad/s, m/s] as last measured (a copy)."""
        return np.array(self._x)

    @property
    def q_goal(self) -> FloatArray:
        """Goal joints (3,) [rad, rad, m]."""
        return np.array(self._goal[:3])

    @property
    def p_goal(self) -> FloatArray:
        """Goal position (3,) in m."""
        return np.array(self._goal[3:])

    # ------------------------------------------------------------------------------- render / close
    def render(self) -> NDArray[np.uint8] | None:
        """``rgb_array``: an (H, W, 3) uint8 frame of the boom, goal and trail; ``human``: show it."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from reachboom_gym.envs.render import BoomRenderer

        if self._renderer is None:
            self._renderer = BoomRenderer(self.config.params, human=self.render_mode == "human")
        frame = self._renderer.draw(self.state[:3], self.p_goal, self._trail, self.config.goal_tolerance)
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        """Close the renderer and the backend (hardware: torque off, port closed)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.backend.close()
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
