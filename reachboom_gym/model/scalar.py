"""Single-state fast path of the torque models: the same equations in Python floats and :mod:`math`.

The batched numpy functions of :mod:`reachboom_gym.model.dynamics` pay a per-call overhead of a few
microseconds per array operation, which dominates on one (6,) state (an RK4 step of ``lagrangian``
costs ~0.4 ms there). The planner's closed-loop rollouts and the simulator step one state at a time,
so :func:`reachboom_gym.model.discrete_step` and :func:`reachboom_gym.model.rollout` dispatch here
when given a single state (x (6,), u (3,)) of a torque model. The arithmetic is written in the same
order as :func:`reachboom_gym.model.dynamics._torque_qdd`; the two agree to round-off (the tests hold
them to 1e-12, relative to the scale of the result).

Anything unusual -- a non-finite number, a math domain error, a mass matrix that is not positive --
makes these functions return ``None``, and the caller falls back to the batched path, so the
behaviour there (NaN propagation, the ``ValueError`` of a mass matrix that is <= 0) is unchanged.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

from reachboom_gym.model.params import BoomParams

_R2 = 1.0 / math.sqrt(2.0)


class TorqueConstants(NamedTuple):
    """The numbers of one (params, model) pair that the scalar dynamics need (SI units).

    Attributes:
        alpha, beta: I_r(d3) = alpha d3^2 + beta d3^3 (kg, kg/m).
        lam: boom density lambda, kg/m.
        mee: end-effector mass, kg.
        a0, a1, a2: armature (kg*m^2, kg*m^2, kg).
        gx, gy, gz: gravity vector, m/s^2.
        coriolis: the ``lagrangian`` model's Coriolis/centrifugal terms are on (off for ``paper``).
    """

    alpha: float
    beta: float
    lam: float
    mee: float
    a0: float
    a1: float
    a2: float
    gx: float
    gy: float
    gz: float
    coriolis: bool


@lru_cache(maxsize=64)
def torque_constants(params: BoomParams, model: str) -> TorqueConstants:
    """The :class:`TorqueConstants` of ``params`` under torque model ``model`` (cached; params is frozen)."""
    lam, mee = float(params.boom_density), float(params.ee_mass)
    if model == "lagrangian":
        alpha, beta = mee, lam / 3.0
    elif model == "paper":
        alpha, beta = 2.0 * mee, 4.0 * lam / 3.0
    else:
        raise ValueError(f"model {model!r} is not a torque model; accepted: ['paper', 'lagrangian']")
    a0, a1, a2 = (float(v) for v in params.armature)
    gx, gy, gz = (float(v) for v in params.gravity_vector)
    return TorqueConstants(alpha, beta, lam, mee, a0, a1, a2, gx, gy, gz, model == "lagrangian")


def qdd_scalar(
    t1: float,
    t2: float,
    d3: float,
    w1: float,
    w2: float,
    w3: float,
    u0: float,
    u1: float,
    u2: float,
    k: TorqueConstants,
) -> tuple[float, float, float] | None:
    """Joint accelerations M^-1 (u - G - C) of one state, (rad/s^2, rad/s^2, m/s^2).

    Args:
        t1, t2, d3: joint positions (rad, rad, m).
        w1, w2, w3: joint rates (rad/s, rad/s, m/s).
        u0, u1, u2: torques and boom force (N*m, N*m, N).
        k: constants from :func:`torque_constants`.

    Returns:
        (qdd1, qdd2, qdd3), or ``None`` if the mass matrix is not positive here (or NaN).
    """
    alpha, beta, lam, mee = k.alpha, k.beta, k.lam, k.mee
    gx, gy, gz = k.gx, k.gy, k.gz
    ir = (alpha + beta * d3) * d3 * d3
    s2t = math.sin(2.0 * t2)
    h = 0.5 * (1.0 - s2t)
    m1 = ir * h + k.a0
    m2 = ir + k.a1
    m3 = mee + lam * d3 + k.a2
    if not (m1 > 0.0 and m2 > 0.0 and m3 > 0.0):
        return None
    c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
    cp, cm = c1 + 1.0, c1 - 1.0
    ux = 0.5 * (s2 * cp - c2 * cm)
    uy = -s1 * (c2 - s2) * _R2
    uz = 0.5 * (c2 * cp - s2 * cm)
    gu = gx * ux + gy * uy + gz * uz
    g1 = _R2 * (gx * (-uy) + gy * (ux - uz) + gz * uy)  # g . du/dtheta1, du/dtheta1 = z1 x u
    g2 = gx * (0.5 * (c2 * cp + s2 * cm)) + gy * (s1 * (c2 + s2) * _R2) + gz * (0.5 * (-s2 * cp - c2 * cm))
    kk = mee * d3 + 0.5 * lam * d3 * d3
    dk = mee + lam * d3
    r1 = u0 + g1 * kk
    r2 = u1 + g2 * kk
    r3 = u2 + gu * dk
    if k.coriolis:
        dir_ = (2.0 * alpha + 3.0 * beta * d3) * d3
        m11_2 = -ir * math.cos(2.0 * t2)
        m11_3 = dir_ * h
        r1 = r1 - (m11_2 * w2 + m11_3 * w3) * w1
        r2 = r2 - (dir_ * w3 * w2 - 0.5 * m11_2 * w1 * w1)
        r3 = r3 - (0.5 * lam * w3 * w3 - 0.5 * (m11_3 * w1 * w1 + dir_ * w2 * w2))
    return r1 / m1, r2 / m2, r3 / m3


def rk4_scalar(
    x: list[float], u: list[float], h: float, substeps: int, k: TorqueConstants
) -> list[float] | None:
    """``substeps`` RK4 steps of length ``h`` s of one state under a held input, in Python floats.

    Args:
        x: state, 6 floats [rad, rad, m, rad/s, rad/s, m/s].
        u: input, 3 floats (N*m, N*m, N).
        h: RK4 step, s.
        substeps: number of RK4 steps.
        k: constants from :func:`torque_constants`.

    Returns:
        The state after ``substeps * h`` s (6 floats), or ``None`` on anything the batched path must
        handle (non-finite values, a math domain error or overflow, a mass matrix that is not positive).
    """
    q0, q1, q2, v0, v1, v2 = x
    u0, u1, u2 = u
    hh, h6 = 0.5 * h, h / 6.0
    try:
        for _ in range(substeps):
            a = qdd_scalar(q0, q1, q2, v0, v1, v2, u0, u1, u2, k)
            if a is None:
                return None
            a10, a11, a12 = a
            # stage 2 at x + h/2 k1; k1 = (v, a1)
            p0, p1, p2 = q0 + hh * v0, q1 + hh * v1, q2 + hh * v2
            b0, b1, b2 = v0 + hh * a10, v1 + hh * a11, v2 + hh * a12
            a = qdd_scalar(p0, p1, p2, b0, b1, b2, u0, u1, u2, k)
            if a is None:
                return None
            a20, a21, a22 = a
            # stage 3 at x + h/2 k2; k2 = (b, a2)
            p0, p1, p2 = q0 + hh * b0, q1 + hh * b1, q2 + hh * b2
            c0, c1, c2 = v0 + hh * a20, v1 + hh * a21, v2 + hh * a22
            a = qdd_scalar(p0, p1, p2, c0, c1, c2, u0, u1, u2, k)
            if a is None:
                return None
            a30, a31, a32 = a
            # stage 4 at x + h k3; k3 = (c, a3)
            p0, p1, p2 = q0 + h * c0, q1 + h * c1, q2 + h * c2
            d0, d1, d2 = v0 + h * a30, v1 + h * a31, v2 + h * a32
            a = qdd_scalar(p0, p1, p2, d0, d1, d2, u0, u1, u2, k)
            if a is None:
                return None
            a40, a41, a42 = a
            # k4 = (d, a4)
            q0 = q0 + h6 * (v0 + 2.0 * b0 + 2.0 * c0 + d0)
            q1 = q1 + h6 * (v1 + 2.0 * b1 + 2.0 * c1 + d1)
            q2 = q2 + h6 * (v2 + 2.0 * b2 + 2.0 * c2 + d2)
            v0 = v0 + h6 * (a10 + 2.0 * a20 + 2.0 * a30 + a40)
            v1 = v1 + h6 * (a11 + 2.0 * a21 + 2.0 * a31 + a41)
            v2 = v2 + h6 * (a12 + 2.0 * a22 + 2.0 * a32 + a42)
    except (ValueError, OverflowError, ZeroDivisionError):
        return None
    out = [q0, q1, q2, v0, v1, v2]
    if not all(map(math.isfinite, out)):
        return None
    return out
