"""Boom-root bending moment from gravity and inertial loads, with analytic Jacobians (pure numpy).

Beam model
----------
The deployed boom is a cantilever clamped at the gimbal centre (the base origin): a uniform rod of
length d3 and linear density lambda along the boom direction u(theta1, theta2), plus the end-effector
point mass m_ee at its tip -- the same mass distribution as the ``lagrangian`` dynamics model. The
boom is treated as rigid for the loads (its deflection is not modelled). Tape slides out through the
root, so a material element at distance s from the root moves with

    v(s) = d3_dot u + s u_dot,        a(s) = d3_ddot u + 2 d3_dot u_dot + s u_ddot,

(the Coriolis term 2 d3_dot u_dot appears because every element also moves outward at d3_dot). The
root must supply each element's inertial load minus its weight, dm (a(s) - g). The moment of those
loads about the root is the bending moment the root section carries::

    M_root = integral_0^d3 s u x (a(s) - g) lambda ds + d3 u x (a(d3) - g) m_ee
           = u x [ S1 (2 d3_dot u_dot - g) + S2 u_ddot ],

with the first and second mass moments S1 = m_ee d3 + lambda d3^2 / 2 (kg*m) and
S2 = m_ee d3^2 + lambda d3^3 / 3 (kg*m^2). M_root is perpendicular to u (no torsion, which the gimbal
cannot apply), and the axial acceleration d3_ddot drops out (axial loads do not bend the boom). For
the ``lagrangian`` model the projections of M_root onto the gimbal axes are exactly the joint torques
less the armature's share, z1 . M_root = tau1 - a1 theta1_ddot and z2' . M_root = tau2 - a2 theta2_ddot
(the tests check it), so this is the same physics the planner's dynamics use.

The joint accelerations come from the named dynamics model, qdd = f(x, u): for ``paper`` and
``lagrangian`` the inputs are torques (N*m, N*m, N), for ``accel`` the input *is* qdd. The beam model
(rod + tip mass) is the same for all three; only the predicted motion differs.

The boom is safe while |M_root| <= ``BoomParams.bending_moment_max``, the moment at which the tape
spring's root section buckles (kinks) -- see the attribute's docstring for the default's source. The
planner's constraint is g = |M_root| - M_max <= 0 (N*m), linearized like the dynamics.

Derivatives
-----------
Every direction vector here is R_z1(theta1) v0(theta2), so with K = [z1]x and t = du/dtheta2,
d/dtheta1 = K (applied on the left), du/dtheta2 = t and dt/dtheta2 = -u. Hence::

    u_dot  = w1 K u + w2 t
    u_ddot = qdd1 K u + qdd2 t + w1^2 K K u + 2 w1 w2 K t - w2^2 u

and every partial derivative below follows from those two rules (no finite differences).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.model.dynamics import _torque_qdd_jac, check_model, dynamics_jacobians
from reachboom_gym.model.kinematics import DIRECTION_BASIS, Z1, direction_derivatives, trig_basis
from reachboom_gym.model.params import BoomParams

FloatArray = NDArray[np.float64]

_U_T_BASIS = np.concatenate((DIRECTION_BASIS[0].T, DIRECTION_BASIS[2].T), axis=1)  # (6, 6)
_K = np.array([[0.0, -Z1[2], Z1[1]], [Z1[2], 0.0, -Z1[0]], [-Z1[1], Z1[0], 0.0]])


def _kv(v: FloatArray) -> FloatArray:
    """K v = z1 x v for v (..., 3)."""
    return np.cross(Z1, v)


def _broadcast(x: ArrayLike, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape[-1:] != (6,):
        raise ValueError(f"x must have shape (..., 6) [q (rad, rad, m), qdot], got {x.shape}")
    if u.shape[-1:] != (3,):
        raise ValueError(f"u must have shape (..., 3) [tau1 N*m, tau2 N*m, f3 N], got {u.shape}")
    batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    return np.broadcast_to(x, batch + (6,)), np.broadcast_to(u, batch + (3,))


def mass_moments(d3: ArrayLike, params: BoomParams) -> tuple[FloatArray, FloatArray]:
    """First and second mass moments of the deployed boom about its root.

    Args:
        d3: boom lengths (...), m.
        params: boom parameters (``boom_density`` kg/m, ``ee_mass`` kg).

    Returns:
        S1 = m_ee d3 + lambda d3^2 / 2 (..., kg*m) and S2 = m_ee d3^2 + lambda d3^3 / 3 (..., kg*m^2).
    """
    d3 = np.asarray(d3, dtype=float)
    lam, mee = params.boom_density, params.ee_mass
    return mee * d3 + 0.5 * lam * d3 * d3, mee * d3 * d3 + lam * d3**3 / 3.0


def root_moment_from_accel(x: ArrayLike, qdd: ArrayLike, params: BoomParams) -> FloatArray:
    """Bending-moment vector at the boom root, (..., 3) N*m in the base frame, for given qdd.

    Args:
        x: states (..., 6) [rad, rad, m, rad/s, rad/s, m/s].
        qdd: joint accelerations (..., 3) [rad/s^2, rad/s^2, m/s^2].
        params: boom parameters (gravity included).
    """
    x, qdd = _broadcast(x, qdd)
    u, _, t = direction_derivatives(x[..., 0], x[..., 1])
    w1, w2, w3 = (x[..., i : i + 1] for i in (3, 4, 5))
    a1, a2 = qdd[..., 0:1], qdd[..., 1:2]
    ku, kt = _kv(u), _kv(t)
    udot = w1 * ku + w2 * t
    uddot = a1 * ku + a2 * t + w1 * w1 * _kv(ku) + 2.0 * w1 * w2 * kt - w2 * w2 * u
    s1, s2 = mass_moments(x[..., 2:3], params)
    f = s1 * (2.0 * w3 * udot - params.gravity_vector) + s2 * uddot
    return np.cross(u, f)


def root_moment(x: ArrayLike, u: ArrayLike, params: BoomParams, model: str = "lagrangian") -> FloatArray:
    """Bending-moment vector at the boom root, (..., 3) N*m, under input u of the named model.

    Args:
        x: states (..., 6) [rad, rad, m, rad/s, rad/s, m/s].
        u: inputs (..., 3): torques/force (N*m, N*m, N) for ``paper``/``lagrangian``, accelerations
            for ``accel``.
        params: boom parameters.
        model: dynamics model that turns (x, u) into qdd.
    """
    x, u = _broadcast(x, u)
    f, _, _ = dynamics_jacobians(x, u, params, check_model(model))
    return root_moment_from_accel(x, f[..., 3:], params)


def bending_moment(x: ArrayLike, u: ArrayLike, params: BoomParams, model: str = "lagrangian") -> FloatArray:
    """Magnitude |M_root| (...) in N*m of the boom-root bending moment (see :func:`root_moment`)."""
    return np.linalg.norm(root_moment(x, u, params, model), axis=-1)


def static_bending_moment(q: ArrayLike, params: BoomParams) -> FloatArray:
    """|M_root| (...) in N*m of the boom held at rest at q (..., 3): S1(d3) |u x g|."""
    q = np.asarray(q, dtype=float)
    x = np.concatenate((q, np.zeros_like(q)), axis=-1)
    return np.linalg.norm(root_moment_from_accel(x, np.zeros_like(q), params), axis=-1)


def root_moment_jacobians(
    x: ArrayLike, u: ArrayLike, params: BoomParams, model: str = "lagrangian"
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """M_root and its analytic Jacobians with respect to the state and the input.

    Args:
        x: states (..., 6); u: inputs (..., 3); params, model: as in :func:`root_moment`.

    Returns:
        (M (..., 3) N*m, dM/dx (..., 3, 6), dM/du (..., 3, 3)).
    """
    x, u = _broadcast(x, u)
    qdd, dqdd_dx, dqdd_du = _qdd_and_jacobians(x, u, params, check_model(model))
    batch = x.shape[:-1]

    ut = (trig_basis(x[..., 0], x[..., 1])[..., None, :] @ _U_T_BASIS)[..., 0, :]  # [u, du/dtheta2], by row
    uu, t = ut[..., :3], ut[..., 3:]
    w1, w2, w3 = (x[..., i : i + 1] for i in (3, 4, 5))
    a1, a2 = qdd[..., 0:1], qdd[..., 1:2]
    ku, kt = _kv_rows(uu), _kv_rows(t)
    kku, kkt = _kv_rows(ku), _kv_rows(kt)
    kkku = _kv_rows(kku)
    udot = w1 * ku + w2 * t
    w11, w12, w22 = w1 * w1, 2.0 * w1 * w2, w2 * w2
    uddot = a1 * ku + a2 * t + w11 * kku + w12 * kt - w22 * uu
    d3 = x[..., 2:3]
    lam, mee = params.boom_density, params.ee_mass
    s1 = mee * d3 + 0.5 * lam * d3 * d3
    s2 = mee * d3 * d3 + lam * d3**3 / 3.0
    ds1 = mee + lam * d3
    ds2 = 2.0 * mee * d3 + lam * d3 * d3
    g = params.gravity_vector
    s1w3 = 2.0 * s1 * w3
    f_lin = 2.0 * w3 * udot - g
    # columns crossed with u on the left: F, dF/dx_j (qdd held fixed, j = 0..5), dF/dqdd_1, dF/dqdd_2
    cols = np.empty(batch + (3, 9))
    cols[..., 0] = s1 * f_lin + s2 * uddot
    cols[..., 1] = s1w3 * (w1 * kku + w2 * kt) + s2 * (a1 * kku + a2 * kt + w11 * kkku + w12 * kkt - w22 * ku)
    cols[..., 2] = s1w3 * (w1 * kt - w2 * uu) + s2 * (a1 * kt - a2 * uu + w11 * kkt - w12 * ku - w22 * t)
    cols[..., 3] = ds1 * f_lin + ds2 * uddot
    cols[..., 4] = s1w3 * ku + (2.0 * s2) * (w1 * kku + w2 * kt)
    cols[..., 5] = s1w3 * t + (2.0 * s2) * (w1 * kt - w2 * uu)
    cols[..., 6] = (2.0 * s1) * udot
    cols[..., 7] = s2 * ku
    cols[..., 8] = s2 * t
    crossed = _skew(uu) @ cols  # u x (every column)
    m = crossed[..., 0]
    f_vec = cols[..., 0]
    dm_dx = crossed[..., 1:7].copy()
    kt_cols = np.empty(batch + (3, 2))
    kt_cols[..., 0], kt_cols[..., 1] = ku, t
    dm_dx[..., :2] -= _skew(f_vec) @ kt_cols  # + du/dtheta_i x F = - F x du/dtheta_i
    dm_dqdd = crossed[..., 7:9]  # d3_ddot does not bend the boom
    dm_dx += dm_dqdd @ dqdd_dx[..., :2, :]
    dm_du = dm_dqdd @ dqdd_du[..., :2, :]
    return m, dm_dx, dm_du


def _qdd_and_jacobians(
    x: FloatArray, u: FloatArray, params: BoomParams, model: str
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """qdd (..., 3), d qdd / dx (..., 3, 6), d qdd / du (..., 3, 3) of the named model."""
    if model == "accel":
        batch = x.shape[:-1]
        return np.array(u, dtype=float), np.zeros(batch + (3, 6)), np.broadcast_to(np.eye(3), batch + (3, 3))
    qdd, dqdd_dx, inv_m = _torque_qdd_jac(x, u, params, model)
    dqdd_du = np.zeros(x.shape[:-1] + (3, 3))
    idx = np.arange(3)
    dqdd_du[..., idx, idx] = inv_m
    return qdd, dqdd_dx, dqdd_du


def _kv_rows(v: FloatArray) -> FloatArray:
    """K v = z1 x v for v (..., 3), as a stacked product: each row's result is independent of the batch."""
    return (v[..., None, :] @ _K.T)[..., 0, :]


def _skew(v: FloatArray) -> FloatArray:
    """[v]x (..., 3, 3) with [v]x w = v x w, for v (..., 3)."""
    out = np.zeros(v.shape + (3,))
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1], out[..., 0, 2] = -v2, v1
    out[..., 1, 0], out[..., 1, 2] = v2, -v0
    out[..., 2, 0], out[..., 2, 1] = -v1, v0
    return out


def bending_moment_jacobians(
    x: ArrayLike, u: ArrayLike, params: BoomParams, model: str = "lagrangian"
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """|M_root| and its gradients.

    At |M_root| = 0 the norm has no gradient; the zero subgradient is returned there.

    Args:
        x: states (..., 6); u: inputs (..., 3); params, model: as in :func:`root_moment`.

    Returns:
        (|M| (...) N*m, d|M|/dx (..., 6), d|M|/du (..., 3)).
    """
    m, dm_dx, dm_du = root_moment_jacobians(x, u, params, model)
    norm = np.sqrt(np.sum(m * m, axis=-1))
    unit = (m / np.where(norm > 0.0, norm, 1.0)[..., None])[..., None, :]
    grad_x = (unit @ dm_dx)[..., 0, :]
    grad_u = (unit @ dm_du)[..., 0, :]
    return norm, grad_x, grad_u


# ---------------------------------------------------------------------------- static holding (feasibility)
def holding_limits(params: BoomParams, u_max: ArrayLike | None = None) -> tuple[float, float, float, float]:
    """(tau1_max N*m, tau2_max N*m, f3_max N, M_max N*m) used by the holding checks."""
    um = np.asarray(params.torque_max if u_max is None else u_max, dtype=float).reshape(-1)
    if um.shape != (3,) or not np.all(np.isfinite(um)) or np.any(um <= 0):
        raise ValueError(f"u_max must be 3 finite numbers > 0 (N*m, N*m, N), got {u_max!r}")
    return float(um[0]), float(um[1]), float(um[2]), float(params.bending_moment_max)


def max_holdable_length(
    theta1: ArrayLike,
    theta2: ArrayLike,
    params: BoomParams,
    u_max: ArrayLike | None = None,
    bending: bool = True,
) -> FloatArray:
    """Longest boom length (...) in m that the actuators can hold at rest along direction (theta1, theta2).

    At rest the inputs must equal G(q): |G1| = |du/dtheta1 . g| k(d), |G2| = |du/dtheta2 . g| k(d) and
    |G3| = |u . g| (m_ee + lambda d), with k(d) = m_ee d + lambda d^2 / 2, and (``bending``) the static
    root moment k(d) |u x g| must stay below ``params.bending_moment_max``. Every one of them grows
    with d at a fixed direction, so the holdable lengths along a direction are an interval
    [0, d_hold]; the result is clipped to [0, params.d_max]. Because all loads at the retracted length
    are tiny, a goal with d <= d_hold is also reachable quasi-statically from the retracted start
    (rotate while retracted, then extend along the goal direction -- every point on that path is
    holdable).

    Args:
        theta1, theta2: gimbal angles (...) in rad.
        params: boom parameters; u_max: (tau1, tau2, f3) limits, default ``params.torque_max``.
        bending: include the buckling-moment limit.
    """
    t1, t2 = np.broadcast_arrays(np.asarray(theta1, dtype=float), np.asarray(theta2, dtype=float))
    tau1, tau2, f3, m_max = holding_limits(params, u_max)
    u, du1, du2 = direction_derivatives(t1, t2)
    g = params.gravity_vector
    lam, mee = params.boom_density, params.ee_mass
    with np.errstate(divide="ignore"):
        kstar = np.minimum(tau1 / np.abs(du1 @ g), tau2 / np.abs(du2 @ g))
        if bending:
            kstar = np.minimum(kstar, m_max / np.linalg.norm(np.cross(u, g), axis=-1))
        d_f3 = (
            (f3 / np.abs(u @ g) - mee) / lam if lam > 0 else np.where(f3 >= mee * np.abs(u @ g), np.inf, 0.0)
        )
    kstar = np.where(np.isfinite(kstar), kstar, np.inf)
    if lam > 0:
        d_k = np.where(
            np.isfinite(kstar),
            (-mee + np.sqrt(mee * mee + 2.0 * lam * np.minimum(kstar, 1e12))) / lam,
            np.inf,
        )
    else:
        d_k = kstar / mee
    return np.clip(np.minimum(d_k, d_f3), 0.0, params.d_max)


def is_holdable(
    q: ArrayLike, params: BoomParams, u_max: ArrayLike | None = None, bending: bool = True
) -> NDArray[np.bool_]:
    """Whether the boom can be held at rest at q (..., 3) [rad, rad, m] within the joint ranges."""
    q = np.asarray(q, dtype=float)
    lo, hi = np.asarray(params.q_min), np.asarray(params.q_max)
    in_range = np.all((q >= lo) & (q <= hi), axis=-1)
    return in_range & (q[..., 2] <= max_holdable_length(q[..., 0], q[..., 1], params, u_max, bending))
