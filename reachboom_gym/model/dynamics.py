"""Continuous-time dynamics of the RRP boom, three named models, batched over leading axes.

State x = [theta1, theta2, d3, theta1_dot, theta2_dot, d3_dot] (rad, rad, m, rad/s, rad/s, m/s).

Models (select by name everywhere; :data:`DYNAMICS_MODELS`):

``accel``
    The paper's §5 model: the input is the joint acceleration, u = qddot (rad/s^2, rad/s^2, m/s^2).

``paper``
    The paper's §3 torque model, M(q) qddot + G(q) = u with C = 0, u = [tau1, tau2, f3] (N*m, N*m, N),
    M = m_boom Jv^T Jv + Jw^T I_boom Jw + diag(armature), m_boom = m_ee + lambda d3 and
    I_boom = (lambda d3 / 3 + m_ee) (|p|^2 I - p p^T). Worked out (Jv^T Jv = diag(d3^2 h, d3^2, 1) with
    h = sin^2(theta2 - pi/4), and Jw^T I_boom Jw = m_I d3^2 diag(h, 1, 0)) this M is diagonal:
    M = diag(I_r h + a1, I_r + a2, m_t + a3) with I_r = (2 m_ee + 4 lambda d3 / 3) d3^2 and
    m_t = m_ee + lambda d3 (the paper's sum counts the rotation of the mass twice). G = dV/dq with
    V = (lambda d3 / 2 + m_ee) g (-g_hat . p_E); the paper prints G = -grad V (gravity pushing the boom
    up) and drops the product-rule term of d3, both fixed here.

``lagrangian``
    Physically consistent: the deployed boom is a uniform thin rod of length d3 and density lambda
    from the base to the tip, plus the tip mass. Every deployed element moves with the tip's axial
    speed d3_dot along the boom plus the rotation, so with u the boom direction and s the distance
    along it, v(s) = d3_dot u + s (omega x u) and
    T = 1/2 (m_ee + lambda d3) d3_dot^2 + 1/2 (m_ee d3^2 + lambda d3^3 / 3) |omega x u|^2.
    Because d3 (omega x u) is the rotational part of Jv q_dot, whose columns are orthogonal with
    norms d3 sqrt(h) and d3, M is again diagonal, with I_r = m_ee d3^2 + lambda d3^3 / 3 and the
    same m_t. The Coriolis/centrifugal vector comes from the Christoffel symbols of this M:
    c_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k. The deployed mass depending on d3 is an
    idealization (the spool's stored tape is not modelled); with it, T + V is exactly conserved
    without input, which the tests check.

Both torque models share V(q) = -(m_ee d3 + lambda d3^2 / 2) (g . u): gravity acts on the tip mass at
d3 and on the rod's centre of mass at d3 / 2.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.model.kinematics import DIRECTION_BASIS, direction_derivatives, trig_basis
from reachboom_gym.model.params import BoomParams
from reachboom_gym.model.scalar import qdd_terms, torque_constants

_R2 = 1.0 / np.sqrt(2.0)

FloatArray = NDArray[np.float64]

#: Names of the dynamics models.
DYNAMICS_MODELS: tuple[str, ...] = ("accel", "paper", "lagrangian")
#: Models whose input is a torque/force (N*m, N*m, N) rather than an acceleration.
TORQUE_MODELS: tuple[str, ...] = ("paper", "lagrangian")


def check_model(model: str) -> str:
    """Return ``model`` if it names a dynamics model, else raise ``ValueError`` naming the choices."""
    if model not in DYNAMICS_MODELS:
        raise ValueError(f"unknown dynamics model {model!r}; accepted: {list(DYNAMICS_MODELS)}")
    return model


def _inertia_coeffs(params: BoomParams, model: str) -> tuple[float, float]:
    """(alpha, beta) with I_r(d3) = alpha d3^2 + beta d3^3 for a torque model."""
    lam, mee = params.boom_density, params.ee_mass
    if model == "lagrangian":
        return mee, lam / 3.0
    if model == "paper":
        return 2.0 * mee, 4.0 * lam / 3.0
    raise ValueError(f"model {model!r} has no mass matrix; torque models: {list(TORQUE_MODELS)}")


def _check_state(x: ArrayLike) -> FloatArray:
    x = np.asarray(x, dtype=float)
    if x.shape[-1:] != (6,):
        raise ValueError(f"x must have shape (..., 6) [q (rad, rad, m), qdot], got {x.shape}")
    return x


def mass_diagonal(q: ArrayLike, params: BoomParams, model: str = "lagrangian") -> FloatArray:
    """Diagonal of M(q), (..., 3): (kg*m^2, kg*m^2, kg). M is diagonal for both torque models."""
    q = np.asarray(q, dtype=float)
    alpha, beta = _inertia_coeffs(params, check_model(model))
    t2, d3 = q[..., 1], q[..., 2]
    ir = (alpha + beta * d3) * d3 * d3
    h = 0.5 * (1.0 - np.sin(2.0 * t2))
    a = params.armature
    return np.stack((ir * h + a[0], ir + a[1], params.ee_mass + params.boom_density * d3 + a[2]), axis=-1)


def mass_matrix(q: ArrayLike, params: BoomParams, model: str = "lagrangian") -> FloatArray:
    """Joint-space mass matrix M(q), (..., 3, 3), for q (..., 3) [rad, rad, m]."""
    diag = mass_diagonal(q, params, model)
    out = np.zeros(diag.shape + (3,))
    idx = np.arange(3)
    out[..., idx, idx] = diag
    return out


def potential_energy(q: ArrayLike, params: BoomParams) -> FloatArray:
    """Gravitational potential energy V(q), (...), J (zero at the base height)."""
    q = np.asarray(q, dtype=float)
    u, _, _ = direction_derivatives(q[..., 0], q[..., 1])
    d3 = q[..., 2]
    first_moment = params.ee_mass * d3 + 0.5 * params.boom_density * d3 * d3
    return -first_moment * (u @ params.gravity_vector)


def gravity_torque(q: ArrayLike, params: BoomParams) -> FloatArray:
    """Generalized gravity force G(q) = dV/dq, (..., 3): (N*m, N*m, N)."""
    q = np.asarray(q, dtype=float)
    u, du1, du2 = direction_derivatives(q[..., 0], q[..., 1])
    g = params.gravity_vector
    d3 = q[..., 2]
    k = params.ee_mass * d3 + 0.5 * params.boom_density * d3 * d3
    dk = params.ee_mass + params.boom_density * d3
    return np.stack((-(du1 @ g) * k, -(du2 @ g) * k, -(u @ g) * dk), axis=-1)


def coriolis(x: ArrayLike, params: BoomParams, model: str = "lagrangian") -> FloatArray:
    """Coriolis/centrifugal vector C(q, qdot) qdot, (..., 3): (N*m, N*m, N). Zero for ``paper``."""
    x = _check_state(x)
    if check_model(model) != "lagrangian":
        return np.zeros(x.shape[:-1] + (3,))
    return _coriolis_terms(x, params)[0]


def _coriolis_terms(x: FloatArray, params: BoomParams) -> tuple[FloatArray, ...]:
    """C qdot and the partial derivatives of M's diagonal that build it (lagrangian model)."""
    alpha, beta = _inertia_coeffs(params, "lagrangian")
    t2, d3 = x[..., 1], x[..., 2]
    w1, w2, w3 = x[..., 3], x[..., 4], x[..., 5]
    ir = (alpha + beta * d3) * d3 * d3
    dir_ = (2.0 * alpha + 3.0 * beta * d3) * d3
    s2t, c2t = np.sin(2.0 * t2), np.cos(2.0 * t2)
    h = 0.5 * (1.0 - s2t)
    m11_2 = -ir * c2t
    m11_3 = dir_ * h
    lam = params.boom_density
    c = np.stack(
        (
            (m11_2 * w2 + m11_3 * w3) * w1,
            dir_ * w3 * w2 - 0.5 * m11_2 * w1 * w1,
            0.5 * lam * w3 * w3 - 0.5 * (m11_3 * w1 * w1 + dir_ * w2 * w2),
        ),
        axis=-1,
    )
    return c, ir, dir_, s2t, c2t, h, m11_2, m11_3


def kinetic_energy(x: ArrayLike, params: BoomParams, model: str = "lagrangian") -> FloatArray:
    """Kinetic energy 1/2 qdot^T M qdot, (...), J (armature included)."""
    x = _check_state(x)
    diag = mass_diagonal(x[..., :3], params, model)
    return 0.5 * np.sum(diag * x[..., 3:] ** 2, axis=-1)


def total_energy(x: ArrayLike, params: BoomParams, model: str = "lagrangian") -> FloatArray:
    """T + V, (...), J."""
    x = _check_state(x)
    return kinetic_energy(x, params, model) + potential_energy(x[..., :3], params)


def dynamics(x: ArrayLike, u: ArrayLike, params: BoomParams, model: str = "accel") -> FloatArray:
    """Continuous-time dynamics x_dot = f(x, u), (..., 6).

    Args:
        x: states (..., 6) [rad, rad, m, rad/s, rad/s, m/s].
        u: inputs (..., 3): accelerations (rad/s^2, rad/s^2, m/s^2) for ``accel``, else torques and
            force (N*m, N*m, N).
        params: boom parameters.
        model: one of :data:`DYNAMICS_MODELS`.
    """
    x = _check_state(x)
    u = np.asarray(u, dtype=float)
    if check_model(model) == "accel":
        qdd = np.broadcast_to(u, x.shape[:-1] + (3,))
    else:
        qdd = _torque_qdd(x, u, params, model)
    return np.concatenate((x[..., 3:], qdd), axis=-1)


def _torque_qdd(x: FloatArray, u: FloatArray, params: BoomParams, model: str) -> FloatArray:
    """qdd = M^-1 (u - G - C), (..., 3), for a torque model.

    The equations of :func:`mass_diagonal`, :func:`gravity_torque` and :func:`coriolis` written out on
    scalar arrays (no stacking): :func:`reachboom_gym.model.scalar.qdd_terms`, the expression the
    single-state path :func:`reachboom_gym.model.scalar.qdd_scalar` evaluates in Python floats.
    """
    k = torque_constants(params, model)
    m1, m2, m3, r1, r2, r3 = qdd_terms(
        x[..., 0], x[..., 1], x[..., 2], x[..., 3], x[..., 4], x[..., 5],
        u[..., 0], u[..., 1], u[..., 2], k, np.sin, np.cos,
    )  # fmt: skip
    if np.any(m1 <= 0.0) or np.any(m2 <= 0.0) or np.any(m3 <= 0.0):  # NaN states propagate as NaN
        _checked_mass(np.zeros(1))
    out = np.empty(np.broadcast_shapes(x.shape[:-1], u.shape[:-1]) + (3,))
    out[..., 0] = r1 / m1
    out[..., 1] = r2 / m2
    out[..., 2] = r3 / m3
    return out


def _checked_mass(m: FloatArray) -> FloatArray:
    if np.any(m <= 0.0):  # a NaN state is not a singular mass matrix: its NaN propagates
        raise ValueError(
            "the mass matrix is singular at this state (zero armature at theta2 = pi/4, where the boom "
            "lies along z1 and theta1 moves no mass); use a nonzero BoomParams.armature"
        )
    return m


def dynamics_jacobians(
    x: ArrayLike, u: ArrayLike, params: BoomParams, model: str = "accel"
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """f(x, u) and its analytic Jacobians.

    Returns:
        (f, F_x, F_u) with shapes (..., 6), (..., 6, 6), (..., 6, 3).
    """
    x = _check_state(x)
    u = np.asarray(u, dtype=float)
    batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    x = np.broadcast_to(x, batch + (6,))
    u = np.broadcast_to(u, batch + (3,))
    fx = np.zeros(batch + (6, 6))
    fu = np.zeros(batch + (6, 3))
    idx = np.arange(3)
    fx[..., idx, idx + 3] = 1.0
    if check_model(model) == "accel":
        fu[..., idx + 3, idx] = 1.0
        return np.concatenate((x[..., 3:], u), axis=-1), fx, fu
    qdd, dqdd_dx, inv_m = _torque_qdd_jac(x, u, params, model)
    fx[..., 3:, :] = dqdd_dx
    fu[..., idx + 3, idx] = inv_m
    return np.concatenate((x[..., 3:], qdd), axis=-1), fx, fu


@lru_cache(maxsize=16)
def _gravity_coefficients(gx: float, gy: float, gz: float) -> FloatArray:
    """C (6, 5): [g.u, g.du/dt1, g.du/dt2, g.d2u/dt1^2, g.d2u/dt1dt2] = trig_basis(t1, t2) @ C."""
    out = np.einsum("vab,a->bv", DIRECTION_BASIS, np.array([gx, gy, gz]))
    out.setflags(write=False)
    return out


def _torque_qdd_jac(
    x: FloatArray, u: FloatArray, params: BoomParams, model: str
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """qdd (..., 3), d qdd / dx (..., 3, 6) and 1/M_ii (..., 3) for a torque model.

    Written with scalar arrays assigned in place (no stacking): this is the hot path of the planner.
    """
    kc = torque_constants(params, model)
    alpha, beta, lam, mee = kc.alpha, kc.beta, kc.lam, kc.mee
    t1, t2, d3 = x[..., 0], x[..., 1], x[..., 2]
    w1, w2, w3 = x[..., 3], x[..., 4], x[..., 5]

    ir = (alpha + beta * d3) * d3 * d3
    dir_ = (2.0 * alpha + 3.0 * beta * d3) * d3
    ddir = 2.0 * alpha + 6.0 * beta * d3
    s2t, c2t = np.sin(2.0 * t2), np.cos(2.0 * t2)
    h = 0.5 * (1.0 - s2t)
    m1 = ir * h + kc.a0
    m2 = ir + kc.a1
    m3 = mee + lam * d3 + kc.a2
    if np.any(m1 <= 0.0) or np.any(m2 <= 0.0) or np.any(m3 <= 0.0):  # NaN states propagate as NaN
        _checked_mass(np.zeros(1))
    i1, i2, i3 = 1.0 / m1, 1.0 / m2, 1.0 / m3

    # g . u and its derivatives (du/dtheta1, du/dtheta2, d2u/dtheta1^2, d2u/dtheta1 dtheta2) are linear
    # in the six trig products of kinematics.trig_basis
    basis = trig_basis(t1, t2)
    # row by row (a stacked product), so a row's result does not depend on the batch it is in
    gdots = (basis[..., None, :] @ _gravity_coefficients(kc.gx, kc.gy, kc.gz))[..., 0, :]
    gu, g1, g2, g11, g12 = (gdots[..., i] for i in range(5))
    k = mee * d3 + 0.5 * lam * d3 * d3
    dk = mee + lam * d3

    m11_2 = -ir * c2t
    m11_3 = dir_ * h
    r1 = u[..., 0] + g1 * k
    r2_ = u[..., 1] + g2 * k
    r3 = u[..., 2] + gu * dk
    dq = np.zeros(x.shape[:-1] + (3, 6))
    # -dG/dq
    dq[..., 0, 0] = g11 * k
    dq[..., 0, 1] = g12 * k
    dq[..., 0, 2] = g1 * dk
    dq[..., 1, 0] = g12 * k
    dq[..., 1, 1] = -gu * k
    dq[..., 1, 2] = g2 * dk
    dq[..., 2, 0] = g1 * dk
    dq[..., 2, 1] = g2 * dk
    dq[..., 2, 2] = gu * lam
    if model == "lagrangian":
        m11_22 = 2.0 * ir * s2t
        m11_23 = -dir_ * c2t
        m11_33 = ddir * h
        w11, w22 = w1 * w1, w2 * w2
        r1 = r1 - (m11_2 * w2 + m11_3 * w3) * w1
        r2_ = r2_ - (dir_ * w3 * w2 - 0.5 * m11_2 * w11)
        r3 = r3 - (0.5 * lam * w3 * w3 - 0.5 * (m11_3 * w11 + dir_ * w22))
        dq[..., 0, 1] -= (m11_22 * w2 + m11_23 * w3) * w1
        dq[..., 0, 2] -= (m11_23 * w2 + m11_33 * w3) * w1
        dq[..., 1, 1] += 0.5 * m11_22 * w11
        dq[..., 1, 2] -= ddir * w3 * w2 - 0.5 * m11_23 * w11
        dq[..., 2, 1] += 0.5 * m11_23 * w11
        dq[..., 2, 2] += 0.5 * (m11_33 * w11 + ddir * w22)
        dq[..., 0, 3] = -(m11_2 * w2 + m11_3 * w3)
        dq[..., 0, 4] = -m11_2 * w1
        dq[..., 0, 5] = -m11_3 * w1
        dq[..., 1, 3] = m11_2 * w1
        dq[..., 1, 4] = -dir_ * w3
        dq[..., 1, 5] = -dir_ * w2
        dq[..., 2, 3] = m11_3 * w1
        dq[..., 2, 4] = dir_ * w2
        dq[..., 2, 5] = -lam * w3
    q1, q2, q3 = r1 * i1, r2_ * i2, r3 * i3
    # - qdd_i dM_ii/dq
    dq[..., 0, 1] -= q1 * m11_2
    dq[..., 0, 2] -= q1 * m11_3
    dq[..., 1, 2] -= q2 * dir_
    dq[..., 2, 2] -= q3 * lam
    inv_m = np.empty(x.shape[:-1] + (3,))
    inv_m[..., 0], inv_m[..., 1], inv_m[..., 2] = i1, i2, i3
    dq *= inv_m[..., :, None]
    qdd = np.empty_like(inv_m)
    qdd[..., 0], qdd[..., 1], qdd[..., 2] = q1, q2, q3
    return qdd, dq, inv_m
