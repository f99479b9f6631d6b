"""The per-step terms of the ReachBoom task, written once for the single env and the vector env.

:func:`step_terms` computes everything a step reports from the state after it: the end-effector
position, distance and success, the stage costs, the constraint values, the violation and out-of-range
flags, the reward and ``terminated``. It is plain arithmetic, so the same code runs on Python floats
(one env: each argument a float, the fastest way to evaluate ~150 scalar operations) and on numpy rows
(the vector env: each argument an (N,) array). The few operations that differ between the two (square
root, trigonometry, the end-effector speed only where the goal is near) come from an ops object,
:data:`FLOAT_OPS` or :data:`ARRAY_OPS`; so do the stage costs and the constraint values (``limits``),
which the array ops compute on (3, N) and (9, N) blocks, three or nine joints per numpy call, with the
float ops' operations in their order (the vector-vs-single tests hold them equal bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from reachboom_gym.config import EnvConfig

_INV_SQRT2 = 1.0 / math.sqrt(2.0)
#: The ``reach`` reward's bonus on the success step, in the ``dense`` reward's units (m per step): the
#: distance penalty of 10 steps at 1 m, so arriving near *and* slow pays more than hovering near.
REACH_BONUS = 10.0
#: What :func:`step_terms` takes per quantity: Python floats (one env) or rows of an array (N envs).
Rows = Sequence[Any] | NDArray[np.float64]

#: Joint names used in constraint names.
JOINT_NAMES = ("theta1", "theta2", "d3")
#: Names of the constraint values in ``info["constraints"]``, in order. Each is g <= 0 when safe:
#: ``action_<j>`` = |u_j| / u_max_j - 1 of the applied action; ``lower_<j>`` = q_min_j - q_j and
#: ``upper_<j>`` = q_j - q_max_j (joint range, rad or m); ``speed_<j>`` = |qd_j| / qd_max_j - 1 of the
#: state after the step; ``speed_demand_<j>`` = |qd_demand_j| / qd_max_j - 1, where qd_demand is the
#: speed the command asks for: for the ``accel`` model qd + u dt (the speed before the step plus the
#: commanded acceleration times dt), for the torque models the speed the plant would reach without the
#: motors' saturation and the joint stops (as the simulator reports it; other backends: the measured
#: speed). A positive ``speed_demand`` means the motor saturates (``motor`` plant) or the joint
#: overspeeds (``ideal``).
CONSTRAINT_NAMES: tuple[str, ...] = (
    tuple(f"action_{j}" for j in JOINT_NAMES)
    + tuple(f"lower_{j}" for j in JOINT_NAMES)
    + tuple(f"upper_{j}" for j in JOINT_NAMES)
    + tuple(f"speed_{j}" for j in JOINT_NAMES)
    + tuple(f"speed_demand_{j}" for j in JOINT_NAMES)
)


class TaskConstants(NamedTuple):
    """The numbers of a task that :func:`step_terms` reads, as Python floats (from :meth:`of`).

    Attributes:
        q_min, q_max: joint range (rad, rad, m); qd_max: joint speed limits (rad/s, rad/s, m/s).
        u_max: actuator limits (action units); inv_u_max: their inverses.
        Q, R: stage-cost weights (6,) and (3,).
        reward_kind: 0 ``paper``, 1 ``dense``, 2 ``sparse``, 3 ``reach``.
        oor_factor: reward factor on the step that ends an episode by leaving the range.
        ideal: the ``ideal`` plant (leaving the range ends the episode); else ``motor`` (it never does).
        goal_tolerance (m), speed_tolerance (m/s): the success condition.
    """

    q_min: tuple[float, float, float]
    q_max: tuple[float, float, float]
    qd_max: tuple[float, float, float]
    u_max: tuple[float, float, float]
    inv_u_max: tuple[float, float, float]
    Q: tuple[float, ...]
    R: tuple[float, ...]
    reward_kind: int
    oor_factor: float
    ideal: bool
    goal_tolerance: float
    speed_tolerance: float

    @classmethod
    def of(cls, config: EnvConfig) -> TaskConstants:
        """The constants of ``config``."""
        p = config.params

        def floats(v: Iterable[float]) -> Any:
            return tuple(float(a) for a in v)

        return cls(
            floats(p.q_min),
            floats(p.q_max),
            floats(p.qd_max),
            floats(config.u_max),
            floats(1.0 / float(v) for v in config.u_max),
            floats(config.Q),
            floats(config.R),
            {"paper": 0, "dense": 1, "sparse": 2, "reach": 3}[config.reward],
            1.0 + config.max_episode_steps,
            config.plant == "ideal",
            float(config.goal_tolerance),
            float(config.speed_tolerance),
        )


class StepTerms(NamedTuple):
    """What :func:`step_terms` returns (floats for one env, (N,) arrays for the vector env).

    Attributes:
        p_ee: end-effector position (x, y, z), m.
        distance: |p_ee - p_goal|, m.
        success: within ``goal_tolerance`` of the goal and slower than ``speed_tolerance``.
        cost_state, cost_input: e^T Q e and u^T R u.
        constraints: name -> g (<= 0 safe), in :data:`CONSTRAINT_NAMES` order.
        out_of_range: a joint is beyond its range.
        violation: some g > 0, a joint out of range, or a joint stop in contact.
        reward: the step reward.
        terminated: success, or (``ideal`` plant) out of range.
    """

    p_ee: tuple[Any, Any, Any]
    distance: Any
    success: Any
    cost_state: Any
    cost_input: Any
    constraints: dict[str, Any]
    out_of_range: Any
    violation: Any
    reward: Any
    terminated: Any


def ee_velocity(
    q2: Any, v0: Any, v1: Any, v2: Any, c1: Any, s1: Any, c2: Any, s2: Any
) -> tuple[Any, Any, Any]:
    """End-effector velocity J(q) qd (m/s) from d3, the joint rates and cos/sin of theta1, theta2.

    Pure arithmetic: takes Python floats and numpy arrays alike.
    """
    # du/dtheta1 and du/dtheta2 (see reachboom_gym.model.kinematics.direction_derivatives).
    a1 = (-0.5 * s1 * (s2 - c2), -c1 * (c2 - s2) * _INV_SQRT2, -0.5 * s1 * (c2 - s2))
    a2 = (
        0.5 * (c2 * (c1 + 1.0) + s2 * (c1 - 1.0)),
        s1 * (c2 + s2) * _INV_SQRT2,
        0.5 * (-s2 * (c1 + 1.0) - c2 * (c1 - 1.0)),
    )
    u = (
        0.5 * (s2 * (c1 + 1.0) - c2 * (c1 - 1.0)),
        -s1 * (c2 - s2) * _INV_SQRT2,
        0.5 * (c2 * (c1 + 1.0) - s2 * (c1 - 1.0)),
    )
    w0, w1 = q2 * v0, q2 * v1
    return (
        w0 * a1[0] + w1 * a2[0] + v2 * u[0],
        w0 * a1[1] + w1 * a2[1] + v2 * u[1],
        w0 * a1[2] + w1 * a2[2] + v2 * u[2],
    )


def ee_speed(q2: float, v0: float, v1: float, v2: float, c1: float, s1: float, c2: float, s2: float) -> float:
    """End-effector speed |J(q) qd| in m/s from d3, the joint rates and cos/sin of theta1, theta2."""
    vx, vy, vz = ee_velocity(q2, v0, v1, v2, c1, s1, c2, s2)
    return math.sqrt(vx * vx + vy * vy + vz * vz)


@lru_cache(maxsize=16)
def _blocks(k: TaskConstants, n: int) -> tuple[NDArray[np.float64], ...]:
    """The task's constants as contiguous (rows, n) blocks for :meth:`ArrayOps.limits` (an operation
    with a full block is ~3x faster than with a broadcast (rows, 1) column): Q of q and of qd (3, n),
    R (3, n), the limits [u_max, qd_max, qd_max] (9, n), q_min and q_max (3, n); read-only."""
    out = []
    for v in (k.Q[:3], k.Q[3:], k.R, k.u_max + k.qd_max + k.qd_max, k.q_min, k.q_max):
        col = np.array(v, dtype=float).reshape(-1, 1)
        block = np.ascontiguousarray(np.broadcast_to(col, (col.shape[0], n)))
        block.setflags(write=False)
        out.append(block)
    return tuple(out)


class FloatOps:
    """The operations of :func:`step_terms` on Python floats (one env)."""

    sqrt = staticmethod(math.sqrt)
    cos = staticmethod(math.cos)
    sin = staticmethod(math.sin)

    @staticmethod
    def slow_near(
        near: bool,
        q2: float,
        v0: float,
        v1: float,
        v2: float,
        c1: float,
        s1: float,
        c2: float,
        s2: float,
        tol: float,
    ) -> bool:
        """``near`` and the end-effector speed <= ``tol`` (computed only when near)."""
        return near and ee_speed(q2, v0, v1, v2, c1, s1, c2, s2) <= tol

    @staticmethod
    def limits(x: Any, goal: Any, u: Any, d: Any, touching: bool, k: TaskConstants) -> tuple[Any, ...]:
        """Stage costs, constraint values, out-of-range and violation flags of one env (floats); the
        formulas of :meth:`ArrayOps.limits`, written out per joint (the fastest form on floats)."""
        q0, q1, q2, v0, v1, v2 = x
        g0, g1, g2 = goal[0], goal[1], goal[2]
        u0, u1, u2 = u
        d0, d1, d2 = d
        (l0, l1, l2), (h0, h1, h2), (vm0, vm1, vm2), (um0, um1, um2) = k[0], k[1], k[2], k[3]
        Q0, Q1, Q2, Q3, Q4, Q5 = k[5]
        R0, R1, R2 = k[6]
        e0, e1, e2 = q0 - g0, q1 - g1, q2 - g2
        cost_state = Q0 * (e0 * e0) + Q1 * (e1 * e1) + Q2 * (e2 * e2)
        cost_state = cost_state + Q3 * (v0 * v0) + Q4 * (v1 * v1) + Q5 * (v2 * v2)
        cost_input = R0 * (u0 * u0) + R1 * (u1 * u1) + R2 * (u2 * u2)
        b0, b1, b2, b3, b4, b5 = l0 - q0, l1 - q1, l2 - q2, q0 - h0, q1 - h1, q2 - h2
        a0, a1, a2 = abs(u0) / um0 - 1.0, abs(u1) / um1 - 1.0, abs(u2) / um2 - 1.0
        w0, w1, w2 = abs(v0) / vm0 - 1.0, abs(v1) / vm1 - 1.0, abs(v2) / vm2 - 1.0
        r0, r1, r2 = abs(d0) / vm0 - 1.0, abs(d1) / vm1 - 1.0, abs(d2) / vm2 - 1.0
        cons = {
            "action_theta1": a0,
            "action_theta2": a1,
            "action_d3": a2,
            "lower_theta1": b0,
            "lower_theta2": b1,
            "lower_d3": b2,
            "upper_theta1": b3,
            "upper_theta2": b4,
            "upper_d3": b5,
            "speed_theta1": w0,
            "speed_theta2": w1,
            "speed_d3": w2,
            "speed_demand_theta1": r0,
            "speed_demand_theta2": r1,
            "speed_demand_d3": r2,
        }
        out_of_range = max(b0, b1, b2, b3, b4, b5) > 0.0  # q_min - q > 0 exactly when q < q_min
        violation = out_of_range or max(a0, a1, a2, w0, w1, w2, r0, r1, r2) > 0.0 or touching
        return cost_state, cost_input, cons, out_of_range, violation

    @staticmethod
    def scale_where(flag: bool, value: float, factor: float) -> float:
        """``value * factor`` where ``flag``, else ``value``."""
        return value * factor if flag else value


class ArrayOps:
    """The operations of :func:`step_terms` on numpy rows (N,) (the vector env)."""

    sqrt = staticmethod(np.sqrt)
    cos = staticmethod(np.cos)
    sin = staticmethod(np.sin)

    @staticmethod
    def slow_near(
        near: Any, q2: Any, v0: Any, v1: Any, v2: Any, c1: Any, s1: Any, c2: Any, s2: Any, tol: float
    ) -> Any:
        """Per env: ``near`` and the end-effector speed <= ``tol`` (computed where near)."""
        out = near.copy()
        if out.any():
            i = np.flatnonzero(out)
            vx, vy, vz = ee_velocity(q2[i], v0[i], v1[i], v2[i], c1[i], s1[i], c2[i], s2[i])
            out[i] = np.sqrt(vx * vx + vy * vy + vz * vz) <= tol
        return out

    @staticmethod
    def limits(
        x: NDArray[np.float64], goal: NDArray[np.float64], u: NDArray[np.float64], d: Any, touching: Any,
        k: TaskConstants,
    ) -> tuple[Any, ...]:  # fmt: skip
        """:meth:`FloatOps.limits` of N envs on blocks: x (6, N), goal (6, N) (q_goal rows first), u and
        d (3, N). Each joint's numbers come from the same IEEE operations in the same order as on floats
        (the sums run left to right), three or nine joints per numpy call; the constraint values are the
        rows of two fresh blocks."""
        q, v = x[0:3], x[3:6]
        wq, wv, r_col, lim, lo, hi = _blocks(k, x.shape[1])
        e = q - goal[0:3]
        e *= e
        e *= wq
        vv = v * v
        vv *= wv
        cost_state = e[0] + e[1]
        cost_state += e[2]
        cost_state += vv[0]
        cost_state += vv[1]
        cost_state += vv[2]
        uu = u * u
        uu *= r_col
        cost_input = uu[0] + uu[1]
        cost_input += uu[2]
        b = np.empty((6, x.shape[1]))
        np.subtract(lo, q, out=b[0:3])
        np.subtract(q, hi, out=b[3:6])
        g = np.empty((9, x.shape[1]))  # |u| / u_max, |qd| / qd_max, |demand| / qd_max, each - 1
        np.abs(u, out=g[0:3])
        np.abs(v, out=g[3:6])
        np.abs(d, out=g[6:9])
        g /= lim
        g -= 1.0
        rows = (g[0], g[1], g[2], b[0], b[1], b[2], b[3], b[4], b[5], g[3], g[4], g[5], g[6], g[7], g[8])
        cons = dict(zip(CONSTRAINT_NAMES, rows, strict=True))  # action, lower, upper, speed, demand
        out_of_range = b.max(axis=0) > 0.0
        violation = g.max(axis=0) > 0.0
        violation |= out_of_range
        violation |= touching
        return cost_state, cost_input, cons, out_of_range, violation

    @staticmethod
    def scale_where(flag: Any, value: Any, factor: float) -> Any:
        """Per env: ``value * factor`` where ``flag``, else ``value``."""
        return np.where(flag, value * factor, value) if flag.any() else value


FLOAT_OPS = FloatOps()
ARRAY_OPS = ArrayOps()
_new_terms = tuple.__new__


def step_terms(
    x: Rows,
    goal: Rows,
    u: Rows,
    qd_demand: Rows,
    touching: Any,
    k: TaskConstants,
    ops: Any,
) -> StepTerms:
    """All terms of one step (see :class:`StepTerms`), for one env (floats) or many ((N,) rows).

    Written out term by term (no helpers, no loops): on floats this is the single env's hot path, where
    every call and container costs as much as the arithmetic.

    Args:
        x: the state after the step: q (rad, rad, m) then qd (rad/s, rad/s, m/s), 6 entries.
        goal: q_goal (3) then p_goal (3, m).
        u: the applied action (3, action units).
        qd_demand: the speeds the command asks for (3; see :data:`CONSTRAINT_NAMES`).
        touching: a joint stop was in contact during the step (counts as a violation).
        k: the task's constants.
        ops: :data:`FLOAT_OPS` or :data:`ARRAY_OPS`.
    """
    q0, q1, q2, v0, v1, v2 = x
    gx, gy, gz = goal[3], goal[4], goal[5]
    u0, u1, u2 = u
    _, _, _, _, iu, _, _, kind, oor_factor, ideal, tol, speed_tol = k
    # End-effector position: the closed form of reachboom_gym.model.forward_kinematics.
    c1, s1, c2, s2 = ops.cos(q0), ops.sin(q0), ops.cos(q1), ops.sin(q1)
    ca, cb = c1 + 1.0, c1 - 1.0
    px = q2 * (0.5 * (s2 * ca - c2 * cb))
    py = q2 * (-s1 * (c2 - s2) * _INV_SQRT2)
    pz = q2 * (0.5 * (c2 * ca - s2 * cb))
    ex, ey, ez = px - gx, py - gy, pz - gz
    distance = ops.sqrt(ex * ex + ey * ey + ez * ez)
    success = ops.slow_near(distance <= tol, q2, v0, v1, v2, c1, s1, c2, s2, speed_tol)
    cost_state, cost_input, cons, out_of_range, violation = ops.limits(x, goal, u, qd_demand, touching, k)
    if kind == 0:
        reward = -(cost_state + cost_input)
    elif kind == 1 or kind == 3:
        n0, n1, n2 = u0 * iu[0], u1 * iu[1], u2 * iu[2]
        reward = -distance - (0.01 / 3.0) * (n0 * n0 + n1 * n1 + n2 * n2)
        if kind == 3:  # reach: dense plus REACH_BONUS on the success step (near *and* slow)
            reward = reward + REACH_BONUS * success
    else:
        reward = success - 1.0  # 0 on success, else -1 (bools subtract as 0/1, floats or arrays)
    if ideal:  # leaving the range ends the episode: it costs as if that step repeated to the end
        reward = ops.scale_where(out_of_range, reward, oor_factor)
        terminated = success | out_of_range
    else:
        terminated = success
    return _new_terms(
        StepTerms,
        (
            (px, py, pz),
            distance,
            success,
            cost_state,
            cost_input,
            cons,
            out_of_range,
            violation,
            reward,
            terminated,
        ),
    )
