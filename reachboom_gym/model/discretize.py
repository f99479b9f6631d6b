"""Discrete-time dynamics (RK4 with zero-order-hold input) and its exact linearization.

``discrete_step(x, u, ...)`` integrates one control period ``dt`` with ``substeps`` RK4 steps of
``dt / substeps`` each, u held constant. ``linearize(xs, us, ...)`` returns, for a whole horizon at
once, A_k = d f_d / d x, B_k = d f_d / d u and c_k = f_d(x_k, u_k) - A_k x_k - B_k u_k. The
Jacobians are the exact derivatives of the RK4 map (forward sensitivities propagated through every
stage with the analytic continuous-time Jacobians), not finite differences; there is no Python loop
over the horizon, only over the 4 * substeps stages.

For the ``accel`` model RK4 is exact (a double integrator with constant input), so both functions
take the closed form q+ = q + dt qd + dt^2/2 u, qd+ = qd + dt u.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.model.dynamics import TORQUE_MODELS, _torque_qdd_jac, check_model, dynamics
from reachboom_gym.model.params import BoomParams
from reachboom_gym.model.scalar import rk4_scalar, torque_constants

FloatArray = NDArray[np.float64]


def _check_dt(dt: float, substeps: int) -> None:
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite time step > 0 s, got {dt!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")


def accel_matrices(dt: float) -> tuple[FloatArray, FloatArray]:
    """Exact discrete (A (6, 6), B (6, 3)) of the ``accel`` double integrator over ``dt`` s."""
    a = np.eye(6)
    a[:3, 3:] = dt * np.eye(3)
    b = np.vstack((0.5 * dt * dt * np.eye(3), dt * np.eye(3)))
    return a, b


def discrete_step(
    x: ArrayLike,
    u: ArrayLike,
    dt: float,
    params: BoomParams,
    model: str = "accel",
    substeps: int = 1,
) -> FloatArray:
    """One control period of the dynamics: x_{k+1} = f_d(x_k, u_k), (..., 6).

    Args:
        x: states (..., 6) [rad, rad, m, rad/s, rad/s, m/s].
        u: inputs (..., 3), held for ``dt`` (units as in :func:`dynamics`).
        dt: control period, s.
        params: boom parameters.
        model: dynamics model name.
        substeps: RK4 steps per control period.
    """
    _check_dt(dt, substeps)
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if check_model(model) == "accel":
        q, v = x[..., :3], x[..., 3:]
        return np.concatenate((q + dt * v + (0.5 * dt * dt) * u, v + dt * u), axis=-1)
    h = dt / substeps
    if x.shape == (6,) and u.shape == (3,):  # one state: Python floats (see reachboom_gym.model.scalar)
        out = rk4_scalar(x.tolist(), u.tolist(), h, int(substeps), torque_constants(params, model))
        if out is not None:
            return np.array(out)
    for _ in range(substeps):
        k1 = dynamics(x, u, params, model)
        k2 = dynamics(x + 0.5 * h * k1, u, params, model)
        k3 = dynamics(x + 0.5 * h * k2, u, params, model)
        k4 = dynamics(x + h * k3, u, params, model)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def rollout(
    x0: ArrayLike,
    us: ArrayLike,
    dt: float,
    params: BoomParams,
    model: str = "accel",
    substeps: int = 1,
) -> FloatArray:
    """States (..., N + 1, 6) from x0 (..., 6) under inputs us (..., N, 3) held dt s each."""
    x = np.asarray(x0, dtype=float)
    us = np.asarray(us, dtype=float)
    if x.shape == (6,) and us.ndim == 2 and us.shape[1] == 3 and check_model(model) in TORQUE_MODELS:
        fast = _rollout_scalar(x, us, dt, params, model, substeps)
        if fast is not None:
            return fast
    out = [x]
    for k in range(us.shape[-2]):
        x = discrete_step(x, us[..., k, :], dt, params, model, substeps)
        out.append(x)
    return np.stack(out, axis=-2)


def _rollout_scalar(
    x0: FloatArray, us: FloatArray, dt: float, params: BoomParams, model: str, substeps: int
) -> FloatArray | None:
    """:func:`rollout` of one state in Python floats; None if a step needs the batched path."""
    _check_dt(dt, substeps)
    k = torque_constants(params, model)
    h = dt / substeps
    x = x0.tolist()
    out = [x]
    for u in us.tolist():
        nxt = rk4_scalar(x, u, h, int(substeps), k)
        if nxt is None:
            return None
        x = nxt
        out.append(x)
    return np.array(out)


def linearize(
    xs: ArrayLike,
    us: ArrayLike,
    dt: float,
    params: BoomParams,
    model: str = "accel",
    substeps: int = 1,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Affine model x_{k+1} ~ A_k x_k + B_k u_k + c_k about (x_k, u_k), for all k at once.

    Args:
        xs: states (..., 6) (e.g. (N, 6) for a horizon; the k-th next state is not needed).
        us: inputs (..., 3), same leading shape.
        dt, params, model, substeps: as in :func:`discrete_step`.

    Returns:
        A (..., 6, 6), B (..., 6, 3), c (..., 6).
    """
    _check_dt(dt, substeps)
    xs = np.asarray(xs, dtype=float)
    us = np.asarray(us, dtype=float)
    if xs.shape[:-1] != us.shape[:-1] or xs.shape[-1:] != (6,) or us.shape[-1:] != (3,):
        raise ValueError(
            f"linearize needs xs (..., 6) and us (..., 3) with equal leading shapes, got "
            f"{xs.shape} and {us.shape}"
        )
    batch = xs.shape[:-1]
    if check_model(model) == "accel":
        a, b = accel_matrices(dt)
        return (
            np.broadcast_to(a, batch + (6, 6)).copy(),
            np.broadcast_to(b, batch + (6, 3)).copy(),
            np.zeros(batch + (6,)),
        )
    return _linearize_torque(xs, us, dt / substeps, int(substeps), params, model)


def _linearize_torque(
    xs: FloatArray, us: FloatArray, h: float, substeps: int, params: BoomParams, model: str
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """RK4 map and its forward sensitivities for a torque model (see :func:`linearize`).

    The sensitivities d x / d (x0, u) are kept as one (..., 6, 9) array S. With f = [qd, qdd(x, u)],
    the stage derivative F_x S + [0 | F_u] is [S_qd; D S + [0 | diag(1/M)]] with D = d qdd / d x
    (..., 3, 6): one batched (3, 6) @ (6, 9) product per RK4 stage, no (6, 6) Jacobian is formed.
    """
    batch = xs.shape[:-1]
    idx = np.arange(3)
    x = xs
    s = np.zeros(batch + (6, 9))
    s[..., np.arange(6), np.arange(6)] = 1.0
    hh, h6 = 0.5 * h, h / 6.0

    def stage(xx: FloatArray, ss: FloatArray) -> tuple[FloatArray, FloatArray]:
        qdd, dq, inv_m = _torque_qdd_jac(xx, us, params, model)
        k = np.empty(batch + (6,))
        k[..., :3] = xx[..., 3:]
        k[..., 3:] = qdd
        ks = np.empty(batch + (6, 9))
        ks[..., :3, :] = ss[..., 3:, :]
        np.matmul(dq, ss, out=ks[..., 3:, :])
        ks[..., idx + 3, idx + 6] += inv_m
        return k, ks

    for _ in range(substeps):
        k1, s1 = stage(x, s)
        k2, s2 = stage(x + hh * k1, s + hh * s1)
        k3, s3 = stage(x + hh * k2, s + hh * s2)
        k4, s4 = stage(x + h * k3, s + h * s3)
        x = x + h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        s = s + h6 * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
    sx, su = np.ascontiguousarray(s[..., :6]), np.ascontiguousarray(s[..., 6:])
    c = x - (sx @ xs[..., None])[..., 0] - (su @ us[..., None])[..., 0]
    return sx, su, c
