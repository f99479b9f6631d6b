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
from collections.abc import Callable
from functools import lru_cache
from typing import Any, NamedTuple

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


def qdd_terms(
    t1: Any,
    t2: Any,
    d3: Any,
    w1: Any,
    w2: Any,
    w3: Any,
    u0: Any,
    u1: Any,
    u2: Any,
    k: TorqueConstants,
    sin: Callable[[Any], Any] = math.sin,
    cos: Callable[[Any], Any] = math.cos,
) -> tuple[Any, Any, Any, Any, Any, Any]:
    """The diagonal of M and the right-hand side u - G - C of the torque models: (m1, m2, m3, r1, r2, r3).

    One expression for both paths: Python floats with :mod:`math` (here, :func:`qdd_scalar`) and numpy
    arrays with ``np.sin`` / ``np.cos`` (:func:`reachboom_gym.model.dynamics._torque_qdd`), so the two
    agree to round-off. qdd = (r1 / m1, r2 / m2, r3 / m3) where every m is > 0; the callers check.

    Args:
        t1, t2, d3: joint positions (rad, rad, m), floats or arrays of one shape.
        w1, w2, w3: joint rates (rad/s, rad/s, m/s).
        u0, u1, u2: torques and boom force (N*m, N*m, N).
        k: constants from :func:`torque_constants`.
        sin, cos: the trigonometric functions of the number type.

    Returns:
        M's diagonal (kg*m^2, kg*m^2, kg) and u - G - C (N*m, N*m, N).
    """
    alpha, beta, lam, mee = k.alpha, k.beta, k.lam, k.mee
    gx, gy, gz = k.gx, k.gy, k.gz
    ir = (alpha + beta * d3) * d3 * d3
    s2t = sin(2.0 * t2)
    h = 0.5 * (1.0 - s2t)
    m1 = ir * h + k.a0
    m2 = ir + k.a1
    m3 = mee + lam * d3 + k.a2
    c1, s1, c2, s2 = cos(t1), sin(t1), cos(t2), sin(t2)
    cp, cm = c1 + 1.0, c1 - 1.0
    # u = (ux, -sy / sqrt(2), uz) is the boom direction. Every product below is (a constant multiplied
    # out in Python) * (an expression without constant factors other than 1/2): CasADi folds
    # c1 * (c2 * x) into (c1 c2) * x, so only this form is the same arithmetic in floats, numpy and
    # CasADi (reachboom_gym.model.casadi_maps matches the float path bit for bit).
    ux = 0.5 * (s2 * cp - c2 * cm)
    sy = s1 * (c2 - s2)
    uz = 0.5 * (c2 * cp - s2 * cm)
    ngy, r2gy, hgx, hgz = -_R2 * gy, _R2 * gy, 0.5 * gx, 0.5 * gz
    gu = gx * ux + ngy * sy + gz * uz
    g1 = hgx * sy + r2gy * (ux - uz) - hgz * sy  # g . du/dtheta1, du/dtheta1 = z1 x u
    g2 = gx * (0.5 * (c2 * cp + s2 * cm)) + r2gy * (s1 * (c2 + s2)) + gz * (0.5 * (-s2 * cp - c2 * cm))
    kk = mee * d3 + 0.5 * lam * d3 * d3
    dk = mee + lam * d3
    r1 = u0 + g1 * kk
    r2 = u1 + g2 * kk
    r3 = u2 + gu * dk
    if k.coriolis:
        dir_ = (2.0 * alpha + 3.0 * beta * d3) * d3
        m11_2 = -ir * cos(2.0 * t2)
        m11_3 = dir_ * h
        r1 = r1 - (m11_2 * w2 + m11_3 * w3) * w1
        r2 = r2 - (dir_ * w3 * w2 - 0.5 * m11_2 * w1 * w1)
        r3 = r3 - (0.5 * lam * w3 * w3 - 0.5 * (m11_3 * w1 * w1 + dir_ * w2 * w2))
    return m1, m2, m3, r1, r2, r3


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
    m1, m2, m3, r1, r2, r3 = qdd_terms(t1, t2, d3, w1, w2, w3, u0, u1, u2, k)
    if not (m1 > 0.0 and m2 > 0.0 and m3 > 0.0):
        return None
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


def _kv(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """z1 x v with z1 = [1, 0, 1] / sqrt(2)."""
    return (-_R2 * v[1], _R2 * (v[0] - v[2]), _R2 * v[1])


def _cross(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _comb(*terms: tuple[float, tuple[float, float, float]]) -> tuple[float, float, float]:
    """sum_i c_i v_i of (c_i, v_i) pairs."""
    x = y = z = 0.0
    for c, v in terms:
        x += c * v[0]
        y += c * v[1]
        z += c * v[2]
    return (x, y, z)


def bending_row_scalar(
    x: list[float], u: list[float], params: BoomParams, model: str
) -> tuple[float, list[float], list[float]] | None:
    """|M_root|, d|M_root|/dx (6) and d|M_root|/du (3) of one (x, u) of a torque model, in floats.

    The equations of :func:`reachboom_gym.model.safety.bending_moment_jacobians` (which the tests hold
    this to, to round-off) for a single row, where numpy's per-call overhead dominates.

    Args:
        x: state, 6 floats [rad, rad, m, rad/s, rad/s, m/s].
        u: input, 3 floats (N*m, N*m, N).
        params: boom parameters; model: ``paper`` or ``lagrangian``.

    Returns:
        (|M| N*m, gradient wrt x, gradient wrt u), or ``None`` where the batched path must decide
        (a mass matrix that is not positive, non-finite numbers).
    """
    k = torque_constants(params, model)
    alpha, beta, lam, mee = k.alpha, k.beta, k.lam, k.mee
    gx, gy, gz = k.gx, k.gy, k.gz
    t1, t2, d3, w1, w2, w3 = x
    if not all(map(math.isfinite, x)) or not all(map(math.isfinite, u)):
        return None
    # --- joint accelerations and their Jacobian (dynamics._torque_qdd_jac)
    ir = (alpha + beta * d3) * d3 * d3
    dir_ = (2.0 * alpha + 3.0 * beta * d3) * d3
    ddir = 2.0 * alpha + 6.0 * beta * d3
    s2t, c2t = math.sin(2.0 * t2), math.cos(2.0 * t2)
    h = 0.5 * (1.0 - s2t)
    m1, m2, m3 = ir * h + k.a0, ir + k.a1, mee + lam * d3 + k.a2
    if not (m1 > 0.0 and m2 > 0.0 and m3 > 0.0):
        return None
    i1, i2 = 1.0 / m1, 1.0 / m2  # d3_ddot does not bend the boom: M_33 is not needed
    c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
    cp, cm = c1 + 1.0, c1 - 1.0
    uu = (0.5 * (s2 * cp - c2 * cm), -s1 * (c2 - s2) * _R2, 0.5 * (c2 * cp - s2 * cm))
    tt = (0.5 * (c2 * cp + s2 * cm), s1 * (c2 + s2) * _R2, 0.5 * (-s2 * cp - c2 * cm))  # du/dtheta2
    ku, kt = _kv(uu), _kv(tt)
    gu = gx * uu[0] + gy * uu[1] + gz * uu[2]
    g1 = gx * ku[0] + gy * ku[1] + gz * ku[2]
    g2 = gx * tt[0] + gy * tt[1] + gz * tt[2]
    kku, kkt = _kv(ku), _kv(kt)
    g11 = gx * kku[0] + gy * kku[1] + gz * kku[2]  # d2u/dtheta1^2 = z1 x (z1 x u)
    g12 = gx * kt[0] + gy * kt[1] + gz * kt[2]  # d2u/dtheta1 dtheta2 = z1 x du/dtheta2
    kk = mee * d3 + 0.5 * lam * d3 * d3
    dk = mee + lam * d3
    m11_2, m11_3 = -ir * c2t, dir_ * h
    r1, r2, r3 = u[0] + g1 * kk, u[1] + g2 * kk, u[2] + gu * dk
    dq = [
        [g11 * kk, g12 * kk, g1 * dk, 0.0, 0.0, 0.0],
        [g12 * kk, -gu * kk, g2 * dk, 0.0, 0.0, 0.0],
        [g1 * dk, g2 * dk, gu * lam, 0.0, 0.0, 0.0],
    ]
    if k.coriolis:
        m11_22, m11_23, m11_33 = 2.0 * ir * s2t, -dir_ * c2t, ddir * h
        w11, w22 = w1 * w1, w2 * w2
        r1 -= (m11_2 * w2 + m11_3 * w3) * w1
        r2 -= dir_ * w3 * w2 - 0.5 * m11_2 * w11
        r3 -= 0.5 * lam * w3 * w3 - 0.5 * (m11_3 * w11 + dir_ * w22)
        dq[0][1] -= (m11_22 * w2 + m11_23 * w3) * w1
        dq[0][2] -= (m11_23 * w2 + m11_33 * w3) * w1
        dq[1][1] += 0.5 * m11_22 * w11
        dq[1][2] -= ddir * w3 * w2 - 0.5 * m11_23 * w11
        dq[2][1] += 0.5 * m11_23 * w11
        dq[2][2] += 0.5 * (m11_33 * w11 + ddir * w22)
        dq[0][3:] = [-(m11_2 * w2 + m11_3 * w3), -m11_2 * w1, -m11_3 * w1]
        dq[1][3:] = [m11_2 * w1, -dir_ * w3, -dir_ * w2]
        dq[2][3:] = [m11_3 * w1, dir_ * w2, -lam * w3]
    a1, a2 = r1 * i1, r2 * i2
    dq[0][1] -= a1 * m11_2
    dq[0][2] -= a1 * m11_3
    dq[1][2] -= a2 * dir_
    dq0 = [v * i1 for v in dq[0]]
    dq1 = [v * i2 for v in dq[1]]
    # --- root moment and its Jacobians (safety.root_moment_jacobians)
    kkku = _kv(kku)
    udot = _comb((w1, ku), (w2, tt))
    w11, w12, w22 = w1 * w1, 2.0 * w1 * w2, w2 * w2
    uddot = _comb((a1, ku), (a2, tt), (w11, kku), (w12, kt), (-w22, uu))
    sm1 = mee * d3 + 0.5 * lam * d3 * d3
    sm2 = mee * d3 * d3 + lam * d3**3 / 3.0
    ds1 = mee + lam * d3
    ds2 = 2.0 * mee * d3 + lam * d3 * d3
    s1w3 = 2.0 * sm1 * w3
    f_lin = (2.0 * w3 * udot[0] - gx, 2.0 * w3 * udot[1] - gy, 2.0 * w3 * udot[2] - gz)
    f_vec = _comb((sm1, f_lin), (sm2, uddot))
    cols = [
        _comb(
            (s1w3 * w1, kku),
            (s1w3 * w2, kt),
            (sm2 * a1, kku),
            (sm2 * a2, kt),
            (sm2 * w11, kkku),
            (sm2 * w12, kkt),
            (-sm2 * w22, ku),
        ),  # fmt: skip
        _comb(
            (s1w3 * w1, kt),
            (-s1w3 * w2, uu),
            (sm2 * a1, kt),
            (-sm2 * a2, uu),
            (sm2 * w11, kkt),
            (-sm2 * w12, ku),
            (-sm2 * w22, tt),
        ),  # fmt: skip
        _comb((ds1, f_lin), (ds2, uddot)),
        _comb((s1w3, ku), (2.0 * sm2 * w1, kku), (2.0 * sm2 * w2, kt)),
        _comb((s1w3, tt), (2.0 * sm2 * w1, kt), (-2.0 * sm2 * w2, uu)),
        _comb(
            (2.0 * sm1, udot),
        ),
    ]
    m = _cross(uu, f_vec)
    dm_dx = [_cross(uu, c) for c in cols]  # columns
    e0, e1 = _cross(ku, f_vec), _cross(tt, f_vec)
    dm_dx[0] = (dm_dx[0][0] + e0[0], dm_dx[0][1] + e0[1], dm_dx[0][2] + e0[2])
    dm_dx[1] = (dm_dx[1][0] + e1[0], dm_dx[1][1] + e1[1], dm_dx[1][2] + e1[2])
    q1, q2 = (
        _cross(uu, (sm2 * ku[0], sm2 * ku[1], sm2 * ku[2])),
        _cross(uu, (sm2 * tt[0], sm2 * tt[1], sm2 * tt[2])),
    )
    norm = math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
    scale = 1.0 / norm if norm > 0.0 else 1.0
    e = (m[0] * scale, m[1] * scale, m[2] * scale)
    eq1 = e[0] * q1[0] + e[1] * q1[1] + e[2] * q1[2]
    eq2 = e[0] * q2[0] + e[1] * q2[1] + e[2] * q2[2]
    grad_x = [
        e[0] * c[0] + e[1] * c[1] + e[2] * c[2] + eq1 * dq0[j] + eq2 * dq1[j] for j, c in enumerate(dm_dx)
    ]
    grad_u = [eq1 * i1, eq2 * i2, 0.0]
    out = [norm, *grad_x, *grad_u]
    if not all(map(math.isfinite, out)):
        return None
    return norm, grad_x, grad_u
