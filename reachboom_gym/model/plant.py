"""The plant as the motors move it: joint speeds saturate and joint stops are hard (pure numpy / floats).

Two plants are accepted wherever a ``plant`` name is taken (:data:`PLANTS`):

- ``motor`` (the default): the XL430s run in velocity mode, so a joint's speed saturates at
  ``params.qd_saturation`` (what the motor can do), and the joint ranges are hard stops: a joint that
  reaches ``q_min``/``q_max`` is held there and the velocity component into the stop is removed (an
  inelastic stop; the component away from it is kept). For the ``accel`` model (q̈ = u, constant over a
  control period) the saturated period is integrated exactly: a joint that reaches its cap mid-period
  coasts at the cap for the rest of it, so the position is exact too; the stops act at the end of the
  period. For the torque models the speeds are clipped and the stops applied after every RK4 substep.
- ``ideal``: the paper's §5 plant, q̈ = u (or the torque model) with no speed cap and no stops: exactly
  :func:`reachboom_gym.model.discrete_step`.

``contact`` is an int8 array (..., 3) per joint: -1 where the lower stop acted during the period
(clamped the position or removed a velocity into it), +1 for the upper stop, 0 otherwise. A joint that
rests on a stop with nothing pushing it into it is not in contact.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.model.discretize import discrete_step
from reachboom_gym.model.dynamics import check_model
from reachboom_gym.model.params import BoomParams
from reachboom_gym.model.scalar import TorqueConstants, rk4_scalar, torque_constants

FloatArray = NDArray[np.float64]
Int8Array = NDArray[np.int8]

#: Accepted ``plant`` names: the saturating motor plant with hard stops (default) and the paper's ideal one.
PLANTS: tuple[str, ...] = ("motor", "ideal")


def check_plant(plant: str) -> str:
    """``plant`` if it is one of :data:`PLANTS`, else ``ValueError`` naming the accepted ones."""
    if not isinstance(plant, str) or plant not in PLANTS:
        raise ValueError(f"unknown plant {plant!r}; accepted: {list(PLANTS)}")
    return plant


def saturated_accel_step(x: ArrayLike, u: ArrayLike, dt: float, qd_saturation: ArrayLike) -> FloatArray:
    """One period of q̈ = u with the joint speeds saturating at ±qd_saturation, integrated exactly.

    The speed follows v(t) = clip(v0 + u t, -c, c); a joint that reaches the cap at t* = (±c - v0) / u
    coasts at it, so q(dt) = q0 + ±c dt - (±c - v0)^2 / (2 u). Joints that stay below the cap take the
    closed form of :func:`reachboom_gym.model.discrete_step` (bit-identical to it). Start speeds beyond
    the cap are taken at the cap (the motor cannot run faster).

    Args:
        x: states (..., 6) [rad, rad, m, rad/s, rad/s, m/s].
        u: joint accelerations (..., 3) [rad/s^2, rad/s^2, m/s^2], held for ``dt``.
        dt: control period, s.
        qd_saturation: speed caps c (3,) > 0 [rad/s, rad/s, m/s].

    Returns:
        The states (..., 6) after ``dt``.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    cap = np.asarray(qd_saturation, dtype=float)
    q, v = x[..., :3], x[..., 3:]
    v = np.clip(v, -cap, cap)
    out = np.concatenate((q + dt * v + (0.5 * dt * dt) * u, v + dt * u), axis=-1)
    vf = out[..., 3:]
    over = np.abs(vf) > cap
    if over.any():
        capped = np.broadcast_to(np.copysign(cap, vf), vf.shape)[over]
        v0 = np.broadcast_to(v, vf.shape)[over]
        a = np.broadcast_to(u, vf.shape)[over]  # nonzero: |v0| <= c < |v0 + a dt|
        q0 = np.broadcast_to(q, vf.shape)[over]
        qs = out[..., :3]
        qs[over] = q0 + dt * capped - (capped - v0) ** 2 / (2.0 * a)
        vf[over] = capped
    return out


def apply_stops(x: ArrayLike, q_min: ArrayLike, q_max: ArrayLike) -> tuple[FloatArray, Int8Array]:
    """Hard joint stops: positions clamped to [q_min, q_max], the velocity into a stop removed.

    Args:
        x: states (..., 6) [rad, rad, m, rad/s, rad/s, m/s].
        q_min, q_max: joint ranges (3,) [rad, rad, m].

    Returns:
        The stopped states (..., 6) (a new array) and the contact (..., 3) int8: -1 where the lower stop
        acted (q < q_min, or q = q_min moving into it), +1 for the upper stop, else 0.
    """
    out = np.array(x, dtype=float)
    lo, hi = np.asarray(q_min, dtype=float), np.asarray(q_max, dtype=float)
    q, v = out[..., :3], out[..., 3:]
    below = (q < lo) | ((q == lo) & (v < 0.0))
    above = (q > hi) | ((q == hi) & (v > 0.0))
    contact = above.astype(np.int8) - below.astype(np.int8)
    if below.any() or above.any():
        np.clip(q, lo, hi, out=q)
        v[(below & (v < 0.0)) | (above & (v > 0.0))] = 0.0
    return out, contact


def saturate_speeds(x: FloatArray, qd_saturation: ArrayLike) -> NDArray[np.bool_]:
    """Clip the speeds of states ``x`` (..., 6) in place to ±qd_saturation (3,); which ones were clipped."""
    cap = np.asarray(qd_saturation, dtype=float)
    v = x[..., 3:]
    over = np.abs(v) > cap
    if over.any():
        np.clip(v, -cap, cap, out=v)
    return over


def motor_step(
    x: ArrayLike,
    u: ArrayLike,
    dt: float,
    params: BoomParams,
    model: str = "accel",
    substeps: int = 1,
) -> tuple[FloatArray, Int8Array, FloatArray]:
    """One control period of the ``motor`` plant, batched over leading axes.

    Args:
        x: states (..., 6) [rad, rad, m, rad/s, rad/s, m/s].
        u: inputs (..., 3) held for ``dt`` (accelerations for ``accel``, N*m, N*m, N for torque models).
        dt: control period, s.
        params: boom parameters (``qd_saturation``, ``q_min``, ``q_max`` and the dynamics').
        model: dynamics model name.
        substeps: RK4 substeps per period (torque models; the speed clip and the stops act after each).

    Returns:
        (next states (..., 6), contact (..., 3) int8 of the period, speed demand (..., 3)): the demand is
        the joint speeds the ideal plant (no cap, no stops) would reach from ``x`` under ``u``
        [rad/s, rad/s, m/s]; for ``accel`` that is v + u dt.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if check_model(model) == "accel":
        nxt = saturated_accel_step(x, u, dt, params.qd_saturation)
        stopped, contact = apply_stops(nxt, params.q_min, params.q_max)
        return stopped, contact, x[..., 3:] + dt * u
    h = dt / substeps
    cur = x
    contact = np.zeros(np.broadcast_shapes(x.shape[:-1], u.shape[:-1]) + (3,), dtype=np.int8)
    changed = False
    for _ in range(int(substeps)):
        cur = np.array(discrete_step(cur, u, h, params, model, 1), dtype=float)
        changed |= bool(saturate_speeds(cur, params.qd_saturation).any())
        cur, acted = apply_stops(cur, params.q_min, params.q_max)
        if acted.any():
            changed = True
            contact = np.where(acted != 0, acted, contact)
    if changed:
        demand = discrete_step(x, u, dt, params, model, substeps)[..., 3:]
    else:
        demand = cur[..., 3:].copy()
    return cur, contact, demand


def _joint_floats(
    q: float, v: float, a: float, dt: float, h: float, cap: float, lo: float, hi: float
) -> tuple[float, float, int]:
    """One saturated, stopped accel period of one joint in Python floats: (q, v, contact)."""
    if v > cap:
        v = cap
    elif v < -cap:
        v = -cap
    vn = v + dt * a
    if vn > cap:
        qn = q + dt * cap - (cap - v) * (cap - v) / (2.0 * a)
        vn = cap
    elif vn < -cap:
        qn = q - dt * cap - (cap + v) * (cap + v) / (2.0 * a)
        vn = -cap
    else:
        qn = q + dt * v + h * a
    if qn < lo or (qn == lo and vn < 0.0):
        return lo, (0.0 if vn < 0.0 else vn), -1
    if qn > hi or (qn == hi and vn > 0.0):
        return hi, (0.0 if vn > 0.0 else vn), 1
    return qn, vn, 0


def limit_floats(
    x: list[float],
    lo: tuple[float, ...],
    hi: tuple[float, ...],
    cap: tuple[float, ...],
    contact: list[int],
) -> bool:
    """The motor limits on one state of 6 floats, in place, after an integration (sub)step: each joint
    rate clipped to +-cap, a joint beyond (or on, moving into) its stop held there with the rate into
    the stop removed and ``contact[j]`` set to -1 / +1. Returns whether a cap or a stop acted."""
    acted = False
    for j in range(3):
        v = x[3 + j]
        if v > cap[j] or v < -cap[j]:
            x[3 + j] = v = math.copysign(cap[j], v)
            acted = True
        qj = x[j]
        if qj < lo[j] or (qj == lo[j] and v < 0.0):
            x[j], contact[j], acted = lo[j], -1, True
            if v < 0.0:
                x[3 + j] = 0.0
        elif qj > hi[j] or (qj == hi[j] and v > 0.0):
            x[j], contact[j], acted = hi[j], 1, True
            if v > 0.0:
                x[3 + j] = 0.0
    return acted


class MotorFloats:
    """The ``motor`` plant of one boom in Python floats (the single env's hot path).

    Same arithmetic as :func:`motor_step` (equal to it to round-off; bit-equal for ``accel``).

    Args:
        params: boom parameters; model: dynamics model name; dt: control period, s; substeps: RK4
            substeps per period (torque models).
    """

    def __init__(self, params: BoomParams, model: str, dt: float, substeps: int) -> None:
        self.params = params
        self.model = check_model(model)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self._h = 0.5 * self.dt * self.dt
        self._cap = tuple(float(c) for c in params.qd_saturation)
        self._lo = tuple(float(c) for c in params.q_min)
        self._hi = tuple(float(c) for c in params.q_max)
        self._k: TorqueConstants | None = None if self.model == "accel" else torque_constants(params, model)

    def accel(
        self, x: list[float], u: tuple[float, float, float]
    ) -> tuple[list[float], tuple[int, int, int] | None]:
        """One ``accel`` period: (next state as 6 floats, contact per joint or None when no stop acted)."""
        dt, h, cap, lo, hi = self.dt, self._h, self._cap, self._lo, self._hi
        q0, q1, q2, v0, v1, v2 = x
        u0, u1, u2 = u
        w0, w1, w2 = v0 + dt * u0, v1 + dt * u1, v2 + dt * u2
        p0, p1, p2 = q0 + dt * v0 + h * u0, q1 + dt * v1 + h * u1, q2 + dt * v2 + h * u2
        # The common case per joint: below its cap, inside its range (start speeds are within the caps).
        k0 = k1 = k2 = 0
        if not (-cap[0] <= w0 <= cap[0] and lo[0] < p0 < hi[0]):
            p0, w0, k0 = _joint_floats(q0, v0, u0, dt, h, cap[0], lo[0], hi[0])
        if not (-cap[1] <= w1 <= cap[1] and lo[1] < p1 < hi[1]):
            p1, w1, k1 = _joint_floats(q1, v1, u1, dt, h, cap[1], lo[1], hi[1])
        if not (-cap[2] <= w2 <= cap[2] and lo[2] < p2 < hi[2]):
            p2, w2, k2 = _joint_floats(q2, v2, u2, dt, h, cap[2], lo[2], hi[2])
        return [p0, p1, p2, w0, w1, w2], (k0, k1, k2) if k0 or k1 or k2 else None

    def torque(
        self, x: list[float], u: tuple[float, float, float]
    ) -> tuple[list[float], tuple[int, int, int], list[float]] | None:
        """One torque-model period: (next state, contact, speed demand), or None where floats fail.

        None (a mass matrix that is not positive, a non-finite value) means: use :func:`motor_step`.
        """
        k = self._k
        assert k is not None
        h = self.dt / self.substeps
        cap, lo, hi = self._cap, self._lo, self._hi
        cur = x
        contact = [0, 0, 0]
        changed = False
        uu = list(u)
        for _ in range(self.substeps):
            nxt = rk4_scalar(cur, uu, h, 1, k)
            if nxt is None:
                return None
            changed |= limit_floats(nxt, lo, hi, cap, contact)
            cur = nxt
        demand = cur[3:]
        if changed:
            free = rk4_scalar(x, uu, h, self.substeps, k)
            if free is None:
                return None
            demand = free[3:]
        return cur, (contact[0], contact[1], contact[2]), demand
