"""Physical bounds: when no admissible input could have succeeded, whatever the policy.

The robustness study asks whether a failure is the policy's or the physics'. These functions answer it
for the perturbations where the limits, not the information, decide:

- a push (:func:`push_bounds`): right after the impulse, a joint moving at qd toward a stop closer than
  its braking distance qd^2 / (2 u_max) *will* leave its range (the accel plant is a double integrator
  with |u| <= u_max per joint; the env ends the episode there), and the time-optimal (bang-bang)
  return of every joint to the goal at rest, :func:`min_time_to_rest`, may exceed the episode's
  remaining time;
- the push envelope (:func:`brakeable_impulse`): the largest impulse the actuator limits can brake,
  from rest at any pose of a region, before the nearest joint stop, whatever its direction;
- a torque plant (:func:`holdable`): a goal q where the plant's gravity load G(q) exceeds the
  actuator's torque limit on some joint cannot be held at rest (an Earth plant under a Mars-tuned boom:
  docs/results/feasibility.md finds only 32 % of the goal volume holdable on Earth).

All in SI units; joint-wise arrays (3,) are [theta1 (rad), theta2 (rad), d3 (m)].
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from reachboom_gym.backends.base import FloatArray
from reachboom_gym.model import BoomParams, gravity_torque, jacobian, mass_diagonal


def _vec(name: str, value: ArrayLike, n: int = 3) -> FloatArray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return arr


def min_time_to_rest(q: ArrayLike, qd: ArrayLike, q_target: ArrayLike, a_max: ArrayLike) -> FloatArray:
    """Per joint, the least time (3,) s to reach q_target at rest from (q, qd) with |q''| <= a_max.

    The time-optimal control of a double integrator is bang-bang with one switch: accelerate with sign
    s = sign(dq - qd |qd| / (2 a)) (dq = q_target - q) to the peak rate v_p, |v_p|^2 = s a dq + qd^2 / 2,
    then brake; the time is (2 |v_p| - s qd) / a. Joints are independent (the accel model is decoupled),
    so the whole state needs the max over joints.

    Args:
        q, qd, q_target: (3,) rad, rad, m and rad/s, rad/s, m/s.
        a_max: acceleration limits (3,) > 0, rad/s^2, rad/s^2, m/s^2.
    """
    q, qd, qt = _vec("q", q), _vec("qd", qd), _vec("q_target", q_target)
    a = _vec("a_max", a_max)
    if np.any(a <= 0):
        raise ValueError(f"a_max must be > 0, got {a_max!r}")
    out = np.zeros(3)
    for i in range(3):
        dq, v, ai = qt[i] - q[i], qd[i], a[i]
        s = dq - v * abs(v) / (2.0 * ai)
        sign = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
        if sign == 0.0:  # on the switching curve: just brake
            out[i] = abs(v) / ai
            continue
        vp = math.sqrt(max(sign * ai * dq + 0.5 * v * v, 0.0))
        out[i] = (2.0 * vp - sign * v) / ai
    return out


def unavoidable_range_exit(
    q: ArrayLike, qd: ArrayLike, q_min: ArrayLike, q_max: ArrayLike, a_max: ArrayLike
) -> FloatArray:
    """Per joint, True (3,) when braking at a_max from (q, qd) still crosses the stop it moves toward.

    Args:
        q, qd: (3,) rad, rad, m and rad/s, rad/s, m/s.
        q_min, q_max: joint range (3,).
        a_max: acceleration limits (3,) > 0.
    """
    q, qd = _vec("q", q), _vec("qd", qd)
    lo, hi, a = _vec("q_min", q_min), _vec("q_max", q_max), _vec("a_max", a_max)
    if np.any(a <= 0):
        raise ValueError(f"a_max must be > 0, got {a_max!r}")
    stop = q + qd * np.abs(qd) / (2.0 * a)
    return np.asarray((stop > hi + 1e-12) | (stop < lo - 1e-12))


def push_bounds(
    x_after: ArrayLike,
    q_goal: ArrayLike,
    time_left: float,
    params: BoomParams,
    a_max: ArrayLike,
) -> dict[str, Any]:
    """What any admissible input could still do after a push left the plant at ``x_after`` (6,).

    Returns:
        ``unavoidable_exit`` (some joint must leave its range: the episode is lost whatever the policy),
        ``min_return_time`` (s, the bang-bang time to the goal joint state at rest, max over joints;
        the 3 cm success ball is reached a little sooner), ``time_left`` (s) and ``too_late``
        (``min_return_time > time_left``: the goal state cannot be reached at rest in time).
    """
    x = _vec("x_after", x_after, 6)
    exit_ = unavoidable_range_exit(x[:3], x[3:], params.q_min, params.q_max, a_max)
    t = float(np.max(min_time_to_rest(x[:3], x[3:], q_goal, a_max)))
    return {
        "unavoidable_exit": bool(np.any(exit_)),
        "min_return_time": t,
        "time_left": float(time_left),
        "too_late": bool(t > time_left),
    }


def rate_per_impulse(
    params: BoomParams, q_low: ArrayLike, q_high: ArrayLike, samples: int = 241
) -> FloatArray:
    """Worst joint-rate jump (3,) per unit impulse at the end effector over the pose box [q_low, q_high].

    The push law of :class:`~reachboom_gym.perturbations.PushBackend` gives joint i the rate jump
    (J(q)^T p)_i / M_ii(q) (the ``lagrangian`` mass matrix's diagonal, armature included); over the
    directions of p its largest magnitude is |p| |J_i(q)| / M_ii(q), with J_i the Jacobian's column i.
    This maximizes |J_i| / M_ii over a ``samples`` x ``samples`` grid of theta2 and d3 in the box
    (neither depends on theta1, the vertical axis). On the default boom it peaks near d3 = 0.22 m, where
    the boom is still light against the gimbal motors' armature but already a long lever.

    Args:
        params: boom parameters.
        q_low, q_high: pose box (3,) rad, rad, m.
        samples: grid points per axis, >= 2.

    Returns:
        (3,) rad/s, rad/s, m/s per N*s.
    """
    lo, hi = _vec("q_low", q_low), _vec("q_high", q_high)
    if np.any(lo > hi):
        raise ValueError(f"q_low must be <= q_high, got {q_low!r} and {q_high!r}")
    if samples < 2:
        raise ValueError(f"samples must be >= 2, got {samples!r}")
    th2, d3 = np.meshgrid(np.linspace(lo[1], hi[1], samples), np.linspace(lo[2], hi[2], samples))
    q = np.stack([np.full_like(th2, lo[0]), th2, d3], axis=-1)
    ratio = np.linalg.norm(jacobian(q), axis=-2) / mass_diagonal(q, params, "lagrangian")
    return np.asarray(ratio.reshape(-1, 3).max(axis=0))


def brakeable_impulse(
    params: BoomParams,
    a_max: ArrayLike,
    q_low: ArrayLike,
    q_high: ArrayLike,
    d3_range: tuple[float, float] | None = None,
) -> float:
    """The largest end-effector impulse |p| (N*s) the actuator limits brake before a joint stop.

    From rest at any pose of the box [q_low, q_high], an impulse of any direction with |p| at most this
    leaves every joint i a rate |qd_i| <= |p| r_i (:func:`rate_per_impulse`, maximized over theta2 of
    the box and d3 over ``d3_range``), whose braking distance qd_i^2 / (2 a_i) at the limit a_max stays
    within the box's margin to joint i's stops, min(q_low_i - q_min_i, q_max_i - q_high_i):
    |p| = min_i sqrt(2 a_i margin_i) / r_i. This ties the push perturbation's envelope to the actuators:
    beyond it a push at a goal near a stop can force the joint out of its range whatever the policy
    (an episode that is also in motion when pushed can be worse off, which the study checks episode by
    episode with :func:`push_bounds`).

    Args:
        params: boom parameters (joint range and mass matrix).
        a_max: acceleration limits (3,) > 0, rad/s^2, rad/s^2, m/s^2.
        q_low, q_high: the pose box (3,) rad, rad, m, inside the joint range.
        d3_range: (min, max) boom length (m) over which the rate jump is maximized; None: the box's.
            Pass the full stroke to cover a boom pushed on its way out.

    Returns:
        The impulse bound, N*s.
    """
    lo, hi, a = _vec("q_low", q_low), _vec("q_high", q_high), _vec("a_max", a_max)
    if np.any(a <= 0):
        raise ValueError(f"a_max must be > 0, got {a_max!r}")
    q_min, q_max = np.asarray(params.q_min, dtype=float), np.asarray(params.q_max, dtype=float)
    margin = np.minimum(lo - q_min, q_max - hi)
    if np.any(lo > hi) or np.any(margin < 0):
        raise ValueError(
            f"pose box [{q_low!r}, {q_high!r}] must be ordered and inside the joint range "
            f"[{params.q_min}, {params.q_max}]"
        )
    box_lo, box_hi = lo.copy(), hi.copy()
    if d3_range is not None:
        d_lo, d_hi = float(d3_range[0]), float(d3_range[1])
        if not (params.d_min <= d_lo <= d_hi <= params.d_max):
            raise ValueError(
                f"d3_range must be (min, max) within [{params.d_min}, {params.d_max}] m, got {d3_range!r}"
            )
        box_lo[2], box_hi[2] = d_lo, d_hi
    r = rate_per_impulse(params, box_lo, box_hi)
    return float(np.min(np.sqrt(2.0 * a * margin) / r))


def holdable(q: ArrayLike, params: BoomParams, torque_max: ArrayLike | None = None) -> bool:
    """True when the gravity load G(q) of ``params`` is within the torque limits on every joint.

    Args:
        q: joint positions (3,) rad, rad, m.
        params: the plant's parameters (its gravity).
        torque_max: (3,) N*m, N*m, N; None: ``params.torque_max``.
    """
    tm = _vec("torque_max", params.torque_max if torque_max is None else torque_max)
    return bool(np.all(np.abs(gravity_torque(_vec("q", q), params)) <= tm))
