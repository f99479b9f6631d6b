"""The ReachBoom task shared by the single, vector and goal-conditioned envs.

Pure numpy (no gymnasium): building an :class:`~reachboom_gym.config.EnvConfig` from the env's keyword
arguments, the default goal region and its seeded rejection sampler, the start state, the observation
bounds, the constraint names and the out-of-range reward rule. The single env and the vector env call the
same functions here, so they sample the same goals from the same random streams.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.backends import Backend, SimBackend
from reachboom_gym.config import ACTUATOR_LIMIT_PRESETS, EnvConfig, resolve_actuator_limits
from reachboom_gym.envs.terms import CONSTRAINT_NAMES, JOINT_NAMES
from reachboom_gym.model import (
    BoomParams,
    check_model,
    forward_kinematics,
    gravity_from_name,
    gravity_torque,
    inverse_kinematics,
)
from reachboom_gym.model.dynamics import TORQUE_MODELS
from reachboom_gym.model.plant import check_plant
from reachboom_gym.model.safety import is_holdable

FloatArray = NDArray[np.float64]

#: Reward kinds accepted by ``reward=`` (see the env docstring for the formulas).
REWARD_KINDS: tuple[str, ...] = ("paper", "dense", "sparse", "reach")
#: RK4 substeps per second of control period for the torque models: 120/s (12 at dt = 0.1 s) keeps
#: one step's error against a 512-substep reference <= 1e-4 (rad, m, rad/s, m/s; max over states in the
#: joint range with |qd| <= qd_max and torques within the XL430 limits; tests/envs/test_integration.py).
#: Fewer do not: 4 substeps err by 3e-3 where the retracted boom's small inertia meets full torque.
TORQUE_SUBSTEPS_PER_SECOND = 120.0


def default_substeps(dynamics: str, dt: float) -> int:
    """RK4 substeps per control period: 1 for the (exactly integrated) accel model, else 120/s, >= 4."""
    if dynamics == "accel":
        return 1
    return max(4, math.ceil(TORQUE_SUBSTEPS_PER_SECOND * dt - 1e-9))


#: The retracted start of the paper's reach task, Cartesian, m.
START_POSITION = (0.0, 0.0, 0.05)
#: Goal candidates examined per rejection-sampling round.
GOAL_BATCH = 16
#: Uniform candidates drawn per generator call.
GOAL_CHUNK = 64
#: Rounds before the sampler gives up (the region admits no goal under this configuration).
GOAL_MAX_ROUNDS = 64

BackendSpec = Backend | Callable[[EnvConfig], Backend] | None


@dataclass(frozen=True)
class GoalRegion:
    """Where reset samples goals when none is given: a joint-space box, filtered.

    A candidate q_goal is drawn uniformly from ``[q_low, q_high]`` and accepted when (a) it lies in the
    joint range, (b) every joint can move there from rest at the start and stop within
    ``reach_fraction`` of the episode under the paper's moderate limits (0.075 rad/s^2, 0.075 rad/s^2,
    0.5 m/s^2) and the joint speed limits ``params.qd_max`` (minimum-time bang-coast-bang per joint), and
    (c) for torque models, gravity at q_goal is statically holdable: |G_i(q_goal)| <= ``hold_fraction``
    * u_max_i. The default box holds the paper's reach goal [0.5, 0.5, 1.5] m (q = [-0.615, 0.236,
    1.658]) and rock-grasp goal [-0.01, -0.07, 0.95] m; in Cartesian terms it is the shell 0.3 m <=
    |p| <= 1.8 m within about 1 rad of the theta1 = 0 plane's reference direction.

    Attributes:
        q_low, q_high: box corners (rad, rad, m).
        reach_fraction: share of the episode within which the goal must be reachable, in (0, 1].
        hold_fraction: share of the actuator limit that may be spent holding the goal against gravity.
    """

    q_low: tuple[float, float, float] = (-1.0, -1.2, 0.3)
    q_high: tuple[float, float, float] = (1.0, 0.6, 1.8)
    reach_fraction: float = 0.6
    hold_fraction: float = 0.7

    def __post_init__(self) -> None:
        lo = np.asarray(self.q_low, dtype=float)
        hi = np.asarray(self.q_high, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError(
                f"goal_region q_low/q_high must be 3 finite numbers, got {self.q_low}, {self.q_high}"
            )
        if np.any(lo > hi):
            raise ValueError(f"goal_region q_low must be <= q_high, got {self.q_low} and {self.q_high}")
        object.__setattr__(self, "q_low", tuple(float(v) for v in lo))
        object.__setattr__(self, "q_high", tuple(float(v) for v in hi))
        for name in ("reach_fraction", "hold_fraction"):
            v = getattr(self, name)
            if not (0.0 < v <= 1.0):
                raise ValueError(f"goal_region {name} must be in (0, 1], got {v!r}")


def resolve_goal_region(region: GoalRegion | Mapping[str, Any] | None, params: BoomParams) -> GoalRegion:
    """A :class:`GoalRegion` from ``None`` (default), a region, or a mapping of its fields."""
    if region is None:
        region = GoalRegion()
    elif isinstance(region, Mapping):
        known = {f.name for f in fields(GoalRegion)}
        bad = sorted(set(region) - known)
        if bad:
            raise ValueError(f"unknown goal_region keys {bad}; accepted: {sorted(known)}")
        region = GoalRegion(**region)
    elif not isinstance(region, GoalRegion):
        raise ValueError(f"goal_region must be a GoalRegion, a mapping of its fields or None, got {region!r}")
    lo, hi = np.asarray(region.q_low), np.asarray(region.q_high)
    if np.any(lo < np.asarray(params.q_min)) or np.any(hi > np.asarray(params.q_max)):
        raise ValueError(
            f"goal_region box [{region.q_low}, {region.q_high}] must lie in the joint range "
            f"[{params.q_min}, {params.q_max}]"
        )
    return region


#: Keys of every step's ``info`` (the single env's and each of the vector env's; see the env docstring).
INFO_KEYS: tuple[str, ...] = (
    "applied_action",
    "requested_action",
    "clipped",
    "constraints",
    "violation",
    "out_of_range",
    "cost_state",
    "cost_input",
    "p_ee",
    "distance",
    "is_success",
    "contact",
    "backend",
)
__all__ = ["CONSTRAINT_NAMES", "INFO_KEYS", "JOINT_NAMES"]


def build_config(
    *,
    dynamics: str = "accel",
    plant: str = "motor",
    gravity: str | float | None = None,
    actuator_limits: str | ArrayLike | None = None,
    dt: float = 0.1,
    substeps: int | None = None,
    max_episode_steps: int = 200,
    goal_tolerance: float = 0.03,
    speed_tolerance: float = 0.05,
    reward: str = "paper",
    params: BoomParams | None = None,
) -> EnvConfig:
    """Validate the env's keyword arguments and build its :class:`EnvConfig`.

    Args:
        dynamics: ``accel``, ``paper`` or ``lagrangian``.
        plant: ``motor`` or ``ideal`` (see :class:`EnvConfig`).
        gravity: preset name (``earth``, ``mars``, ``moon``, ``zero``), a magnitude in m/s^2, or None to
            keep ``params.gravity`` (default Earth).
        actuator_limits: preset (accel model) or 3 numbers; None: ``moderate`` (accel) or
            ``params.torque_max`` (torque models).
        dt: control period, s.
        substeps: RK4 substeps per period; None: :func:`default_substeps`.
        max_episode_steps: episode length in steps.
        goal_tolerance: success radius around the goal, m.
        speed_tolerance: success needs an end-effector speed below this, m/s.
        reward: one of :data:`REWARD_KINDS`.
        params: boom parameters (default :class:`BoomParams`).
    """
    check_model(dynamics)
    check_plant(plant)
    params = params if params is not None else BoomParams()
    if not isinstance(params, BoomParams):
        raise ValueError(f"params must be a BoomParams, got {type(params).__name__}")
    if gravity is not None:
        g = gravity_from_name(gravity) if isinstance(gravity, str) else float(gravity)
        params = params.replace(gravity=g)
    u_max = resolve_actuator_limits(actuator_limits, dynamics, params)
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite control period > 0 s, got {dt!r}")
    if substeps is None:
        substeps = default_substeps(dynamics, float(dt))
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    if (
        isinstance(max_episode_steps, bool)
        or int(max_episode_steps) != max_episode_steps
        or max_episode_steps < 1
    ):
        raise ValueError(f"max_episode_steps must be an integer >= 1, got {max_episode_steps!r}")
    for name, v in (("goal_tolerance", goal_tolerance), ("speed_tolerance", speed_tolerance)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if reward not in REWARD_KINDS:
        raise ValueError(f"unknown reward {reward!r}; accepted: {list(REWARD_KINDS)}")
    return EnvConfig(
        dynamics=dynamics,
        plant=plant,
        params=params,
        u_max=u_max,
        dt=float(dt),
        substeps=int(substeps),
        max_episode_steps=int(max_episode_steps),
        goal_tolerance=float(goal_tolerance),
        speed_tolerance=float(speed_tolerance),
        reward=reward,
    )


def make_backend(spec: BackendSpec, config: EnvConfig, num_envs: int = 1) -> Backend:
    """The env's backend: built from ``config`` (None), given (a Backend), or made by ``spec(config)``.

    Raises ``ValueError`` when the backend's ``dt`` or ``model`` disagree with the config, when it
    declares a ``plant`` other than the config's, or when its ``num_envs`` is not ``num_envs``.
    """
    if spec is None:
        backend: Backend = SimBackend(
            config.params, config.dynamics, config.dt, config.substeps, num_envs, plant=config.plant
        )
    elif isinstance(spec, Backend):
        backend = spec
    elif callable(spec):
        backend = spec(config)
        if not isinstance(backend, Backend):
            raise ValueError(f"backend factory must return a reachboom_gym.backends.Backend, got {backend!r}")
    else:
        raise ValueError(
            f"backend must be None, a Backend or a callable factory(config) -> Backend, got {spec!r}"
        )
    if not math.isclose(float(backend.dt), config.dt, rel_tol=1e-12, abs_tol=0.0):
        raise ValueError(f"backend.dt = {backend.dt!r} s differs from the env's dt = {config.dt!r} s")
    if backend.model != config.dynamics:
        raise ValueError(
            f"backend.model = {backend.model!r} differs from the env's dynamics {config.dynamics!r}"
        )
    plant = getattr(backend, "plant", None)
    if plant is not None and plant != config.plant:
        raise ValueError(f"backend.plant = {plant!r} differs from the env's plant {config.plant!r}")
    if int(getattr(backend, "num_envs", 1)) != num_envs:
        raise ValueError(f"backend.num_envs = {backend.num_envs!r}, the env needs {num_envs}")
    return backend


def start_joints(params: BoomParams) -> FloatArray:
    """Joint positions (3,) of the retracted start: [0, 0, 0.05] (rad, rad, m), at :data:`START_POSITION`.

    Exact zeros rather than IK's round-off (which gives theta2 = -1e-16).
    """
    q = np.array([0.0, 0.0, START_POSITION[2]])
    if not params.d_min <= q[2] <= params.d_max:
        raise ValueError(f"the retracted start d3 = {q[2]} m is outside [{params.d_min}, {params.d_max}] m")
    return q


def joints_from_option(
    options: Mapping[str, Any], cart_key: str, joint_key: str, params: BoomParams
) -> FloatArray | None:
    """Joint positions (3,) from ``options[cart_key]`` (xyz, m; IK) or ``options[joint_key]`` (q).

    Returns None when neither key is given; raises ``ValueError`` for both, bad shapes, NaN, points out of
    reach or joints outside the joint range.
    """
    if cart_key in options and joint_key in options:
        raise ValueError(f"reset options give both {cart_key!r} and {joint_key!r}; give one")
    lo, hi = np.asarray(params.q_min), np.asarray(params.q_max)
    if cart_key in options:
        p = np.asarray(options[cart_key], dtype=float)
        if p.shape != (3,):
            raise ValueError(
                f"options[{cart_key!r}] must be a position [x, y, z] in m, got {options[cart_key]!r}"
            )
        q = inverse_kinematics(p, params)  # raises ValueError for NaN and out-of-reach points
        if np.any(q < lo) or np.any(q > hi):
            raise ValueError(
                f"options[{cart_key!r}] = {p.tolist()} m needs joints {q.tolist()}, outside the joint range "
                f"[{params.q_min}, {params.q_max}]"
            )
        return q
    if joint_key in options:
        q = np.asarray(options[joint_key], dtype=float)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ValueError(
                f"options[{joint_key!r}] must be 3 finite joint positions [rad, rad, m], "
                f"got {options[joint_key]!r}"
            )
        if np.any(q < lo) or np.any(q > hi):
            raise ValueError(
                f"options[{joint_key!r}] = {q.tolist()} is outside the joint range "
                f"[{params.q_min}, {params.q_max}]"
            )
        return q.copy()
    return None


_INPUT_UNITS = ("N*m", "N*m", "N")


def check_holdable_goal(q_goal: FloatArray, config: EnvConfig) -> None:
    """Refuse goals (3,) or (M, 3) that a torque-model env cannot hold at rest within its actuator limits.

    At rest at q_goal the inputs must equal the gravity load G(q_goal); a goal where some |G_j| exceeds
    u_max_j (the XL430 stall torque by default) cannot be held, so no policy can finish there. Uses
    :func:`reachboom_gym.model.safety.is_holdable` (the feasibility map's logic; stall torques only, not
    the bending limit). Accel-model envs take every goal in the joint range.

    Raises:
        ValueError: naming the goal, the joint, the torque (or force) needed and the limit.
    """
    if config.dynamics not in TORQUE_MODELS:
        return
    q = np.asarray(q_goal, dtype=float).reshape(-1, 3)
    ok = is_holdable(q, config.params, config.u_max, bending=False)
    if bool(np.all(ok)):
        return
    bad = q[int(np.argmin(ok))]
    need = np.abs(gravity_torque(bad, config.params))
    limit = np.asarray(config.u_max, dtype=float)
    j = int(np.argmax(need / limit))
    raise ValueError(
        f"goal q = {bad.tolist()} cannot be held at rest: joint {JOINT_NAMES[j]} needs {need[j]:.3g} "
        f"{_INPUT_UNITS[j]} against gravity (g = {config.params.gravity} m/s^2), beyond its limit "
        f"{limit[j]:.3g} {_INPUT_UNITS[j]}; choose a shorter boom or a goal nearer the vertical"
    )


def check_options(options: Mapping[str, Any] | None) -> Mapping[str, Any]:
    """Return ``options`` (or {}) after checking its keys."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict, got {options!r}")
    bad = sorted(set(options) - {"init", "goal", "init_q", "goal_q"})
    if bad:
        raise ValueError(f"unknown reset options {bad}; accepted: ['goal', 'goal_q', 'init', 'init_q']")
    return options


def min_reach_time(dq: FloatArray, a_max: FloatArray, v_max: FloatArray) -> FloatArray:
    """Minimum time (..., 3) s to move each joint by ``dq`` (..., 3) from rest to rest.

    Bang-bang at acceleration ``a_max`` (3,), coasting at ``v_max`` (3,) when the triangle profile's peak
    speed would exceed it.
    """
    d = np.abs(dq)
    tri = 2.0 * np.sqrt(d / a_max)
    trap = d / v_max + v_max / a_max
    return np.where(d <= v_max * v_max / a_max, tri, trap)


def goal_acceptance(
    cand: FloatArray, q_init: FloatArray, config: EnvConfig, region: GoalRegion
) -> NDArray[np.bool_]:
    """Which goal candidates (..., K, 3) the region accepts from starts ``q_init`` (..., 3): (..., K)."""
    p = config.params
    lo, hi = np.asarray(p.q_min), np.asarray(p.q_max)
    ok = np.all((cand >= lo) & (cand <= hi), axis=-1)
    a = np.asarray(ACTUATOR_LIMIT_PRESETS["moderate"])
    t = min_reach_time(cand - q_init[..., None, :], a, np.asarray(p.qd_max))
    ok &= np.all(t <= region.reach_fraction * config.max_episode_steps * config.dt, axis=-1)
    if config.dynamics in TORQUE_MODELS:
        g = gravity_torque(cand, p)
        ok &= np.all(np.abs(g) <= region.hold_fraction * np.asarray(config.u_max), axis=-1)
    return ok


def always_accepted(q_init: FloatArray, config: EnvConfig, region: GoalRegion) -> bool:
    """Whether every point of the region's box passes :func:`goal_acceptance` from all starts (M, 3).

    True for the accel model when the box's farthest corner per joint is reachable in time (the reach
    time grows with |dq|); torque models always need the gravity check.
    """
    if config.dynamics in TORQUE_MODELS:
        return False
    lo, hi = np.asarray(region.q_low), np.asarray(region.q_high)
    q = np.asarray(q_init).reshape(-1, 3)
    far = np.maximum(np.abs(lo - q), np.abs(hi - q))
    a = np.asarray(ACTUATOR_LIMIT_PRESETS["moderate"])
    t = min_reach_time(far, a, np.asarray(config.params.qd_max))
    return bool(np.all(t <= region.reach_fraction * config.max_episode_steps * config.dt))


class GoalSampler:
    """Seeded rejection sampling of goals from a :class:`GoalRegion`, for one env or N at once.

    Each env owns a generator and a stream of candidates q ~ U(box) drawn from it in chunks of
    :data:`GOAL_CHUNK` (one generator call per chunk; the chunk's positions p = FK(q) are computed
    with it). A reset takes the first accepted of the next :data:`GOAL_BATCH` candidates of its stream
    and consumes the stream up to it, so the goals depend only on the env's seed and episode count: a
    single env and a vector env seeded alike draw the same goals, and the vector env samples all resetting
    envs with a few array operations.

    Args:
        num_envs: number of streams.
        config: the task (acceptance depends on dynamics, limits, gravity, episode length).
        region: the goal region.
    """

    def __init__(self, num_envs: int, config: EnvConfig, region: GoalRegion) -> None:
        self.num_envs = num_envs
        self.config = config
        self.region = region
        self.rngs: list[np.random.Generator] = []
        self._low = np.asarray(region.q_low)
        self._span = np.asarray(region.q_high) - self._low
        self._buf = np.zeros((num_envs, GOAL_CHUNK + GOAL_BATCH, 6))  # candidates [q_goal, p_goal]
        self._pos = np.zeros(num_envs, dtype=np.intp)
        self._end = np.zeros(num_envs, dtype=np.intp)
        self._window = np.arange(GOAL_BATCH)

    def set_rngs(self, rngs: list[np.random.Generator]) -> None:
        """Use these generators (one per env) and restart every stream."""
        if len(rngs) != self.num_envs:
            raise ValueError(f"need {self.num_envs} generators, got {len(rngs)}")
        self.rngs = list(rngs)
        self._pos[:] = 0
        self._end[:] = 0
        for i in range(self.num_envs):
            self._top_up(i)

    def _top_up(self, i: int) -> None:
        pos, end = int(self._pos[i]), int(self._end[i])
        rem = end - pos
        buf = self._buf[i]
        buf[:rem] = buf[pos:end].copy()
        q = self._low + self._span * self.rngs[i].random((GOAL_CHUNK, 3))
        buf[rem : rem + GOAL_CHUNK, :3] = q
        buf[rem : rem + GOAL_CHUNK, 3:] = forward_kinematics(q)
        self._pos[i] = 0
        self._end[i] = rem + GOAL_CHUNK

    def _consume(self, rows: NDArray[np.intp], counts: NDArray[np.intp] | int, pos: NDArray[np.intp]) -> None:
        """Advance the streams ``rows`` (at positions ``pos``) by ``counts``; top up the short ones."""
        pos = pos + counts
        self._pos[rows] = pos
        low = pos > self._end[rows] - GOAL_BATCH
        if low.any():
            for i in rows[low]:
                self._top_up(int(i))

    def sample(self, rows: NDArray[np.intp], q_init: FloatArray, accepted: bool | None = None) -> FloatArray:
        """Goals [q_goal, p_goal] (M, 6) for the envs ``rows`` (M,) starting at rest at ``q_init`` (M, 3).

        ``accepted`` caches :func:`always_accepted` for these starts (None: compute it). Raises
        ``ValueError`` (streams advanced) when the region admits nothing in :data:`GOAL_MAX_ROUNDS` *
        :data:`GOAL_BATCH` candidates.
        """
        config, region = self.config, self.region
        if accepted if accepted is not None else always_accepted(q_init, config, region):
            pos = self._pos[rows]
            out = self._buf[rows, pos]  # every candidate passes: take the next one
            self._consume(rows, 1, pos)
            return out
        out = np.empty((rows.size, 6))
        todo = np.arange(rows.size)
        for _ in range(GOAL_MAX_ROUNDS):
            r = rows[todo]
            cand = self._buf[r[:, None], self._pos[r][:, None] + self._window]
            ok = goal_acceptance(cand[..., :3], q_init[todo], config, region)
            first = np.argmax(ok, axis=1)
            found = ok[np.arange(todo.size), first]
            out[todo[found]] = cand[np.flatnonzero(found), first[found]]
            self._consume(r, np.where(found, first + 1, GOAL_BATCH), self._pos[r])
            todo = todo[~found]
            if todo.size == 0:
                return out
        raise ValueError(
            f"the goal region {region} admits no goal from q_init = {q_init[todo[0]].tolist()} under this "
            f"configuration (dynamics {config.dynamics!r}, u_max {config.u_max}, gravity "
            f"{config.params.gravity} m/s^2, {config.max_episode_steps} steps of {config.dt} s); widen it or "
            "pass options={'goal': xyz}"
        )


def state_bounds(config: EnvConfig) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Observation bounds of q (low (3,), high (3,)) and of |qd| (3,): conservative, finite.

    An episode ends the step q leaves the joint range, so an observed q is at most one step outside it.
    In one dimension, a joint that starts at rest inside its range under accelerations <= a has
    |qd| <= sqrt(2 a span) while inside, one step more adds a dt. The bounds take twice that speed and
    twice the distance one step covers at it, with a = the largest acceleration (actuator plus gravity
    over the smallest inertia for the torque models; the factor 2 covers the centrifugal coupling).
    """
    p = config.params
    lo, hi = np.asarray(p.q_min), np.asarray(p.q_max)
    span = hi - lo
    u = np.asarray(config.u_max)
    if config.dynamics in TORQUE_MODELS:
        k = p.ee_mass * p.d_max + 0.5 * p.boom_density * p.d_max**2
        g_max = np.array([k, k, p.ee_mass + p.boom_density * p.d_max]) * p.gravity
        m_min = np.asarray(p.armature) + np.array([0.0, 0.0, p.ee_mass + p.boom_density * p.d_min])
        acc = (u + g_max) / np.maximum(m_min, 1e-9)
    else:
        acc = u
    v = 2.0 * (np.sqrt(2.0 * acc * span) + acc * config.dt)
    margin = 2.0 * (v * config.dt + 0.5 * acc * config.dt**2)
    return lo - margin, hi + margin, v


def goal_position(q_goal: FloatArray) -> FloatArray:
    """Cartesian goal (..., 3) m of goal joints (..., 3)."""
    return forward_kinematics(q_goal)
