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

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.model.dynamics import TORQUE_MODELS, _torque_qdd_jac, check_model, dynamics
from reachboom_gym.model.params import BoomParams
from reachboom_gym.model.scalar import rk4_scalar, torque_constants

FloatArray = NDArray[np.float64]


def rk4_maps(params: BoomParams, model: str, dt: float, substeps: int) -> Any:
    """:func:`reachboom_gym.model.casadi_maps.rk4_maps`, imported on first use (the env's own step
    runs in floats and does not need CasADi)."""
    from reachboom_gym.model.casadi_maps import rk4_maps as maps

    return maps(params, model, dt, substeps)


#: Largest batch :func:`linearize` chains substep Jacobians for (substep states from CasADi): on a
#: horizon (N = 100, 12 substeps) it is 1.4x faster than the forward sensitivities; on 900 points the
#: CasADi pass costs more than numpy's per-call overhead it saves (2x slower).
CHAINED_MAX_BATCH = 256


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
    """:func:`rollout` of one state in one CasADi call (:mod:`reachboom_gym.model.casadi_maps`, the
    float path's arithmetic), else in Python floats; None if a step needs the batched path."""
    _check_dt(dt, substeps)
    if np.all(np.isfinite(x0)) and np.all(np.isfinite(us)):
        fast = rk4_maps(params, model, dt, int(substeps)).rollout(x0, us)
        if fast is not None:
            return fast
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
    small = xs.ndim == 2 and xs.shape[0] <= CHAINED_MAX_BATCH
    if substeps > 1 and small and np.all(np.isfinite(xs)) and np.all(np.isfinite(us)):
        sub = rk4_maps(params, model, dt, int(substeps)).substeps(xs, us)
        if sub is not None:
            return _linearize_chained(xs, us, sub, dt / substeps, params, model)
    return _linearize_torque(xs, us, dt / substeps, int(substeps), params, model)


def _linearize_chained(
    xs: FloatArray, us: FloatArray, sub: FloatArray, h: float, params: BoomParams, model: str
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`linearize` from the substep states ``sub`` (n, S + 1, 6): the S substeps' Jacobians in
    one batched pass over n S points, then chained, A = A_S ... A_1, B = sum_j A_S ... A_j+1 B_j.

    The same derivatives as the forward sensitivities of :func:`_linearize_torque` (the chain rule
    through the substeps), with 4 batched stages instead of 4 S stages of n points each.
    """
    n, s1, _ = sub.shape
    steps = s1 - 1
    a_j, b_j, _ = _linearize_torque(
        sub[:, :steps].reshape(-1, 6), np.repeat(us, steps, axis=0), h, 1, params, model
    )
    a_j, b_j = a_j.reshape(n, steps, 6, 6), b_j.reshape(n, steps, 6, 3)
    s = np.concatenate((a_j[:, 0], b_j[:, 0]), axis=2)  # d x_1 / d (x_0, u), (n, 6, 9)
    for j in range(1, steps):
        s = a_j[:, j] @ s
        s[..., 6:] += b_j[:, j]
    sx, su = np.ascontiguousarray(s[..., :6]), np.ascontiguousarray(s[..., 6:])
    c = sub[:, -1] - (sx @ xs[..., None])[..., 0] - (su @ us[..., None])[..., 0]
    return sx, su, c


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

    def stage0(xx: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:func:`stage` at S = [I | 0] (the first): D S = [D | 0], no product (the same numbers)."""
        qdd, dq, inv_m = _torque_qdd_jac(xx, us, params, model)
        k = np.empty(batch + (6,))
        k[..., :3] = xx[..., 3:]
        k[..., 3:] = qdd
        ks = np.zeros(batch + (6, 9))
        ks[..., idx, idx + 3] = 1.0
        ks[..., 3:, :6] = dq
        ks[..., idx + 3, idx + 6] = inv_m
        return k, ks

    for i in range(substeps):
        k1, s1 = stage0(x) if i == 0 else stage(x, s)
        k2, s2 = stage(x + hh * k1, s + hh * s1)
        k3, s3 = stage(x + hh * k2, s + hh * s2)
        k4, s4 = stage(x + h * k3, s + h * s3)
        x = x + h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        s = s + h6 * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
    sx, su = np.ascontiguousarray(s[..., :6]), np.ascontiguousarray(s[..., 6:])
    c = x - (sx @ xs[..., None])[..., 0] - (su @ us[..., None])[..., 0]
    return sx, su, c


def closed_loop_rollout(
    x0: ArrayLike,
    xs_ref: ArrayLike,
    us_ref: ArrayLike,
    gains: ArrayLike,
    u_max: ArrayLike,
    dt: float,
    params: BoomParams,
    model: str = "lagrangian",
    substeps: int = 1,
    divergence_box: tuple[ArrayLike, ArrayLike] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Nonlinear rollout of one state under time-varying linear feedback about a reference plan.

    u_k = clip(us_ref[k] + gains[k] (x_k - xs_ref[k]), -u_max, u_max), x_{k+1} = f_d(x_k, u_k). For the
    torque models the loop runs in Python floats (:mod:`reachboom_gym.model.scalar`); it equals the
    same loop written with :func:`discrete_step` to round-off.

    Args:
        x0: start state (6,) [rad, rad, m, rad/s, rad/s, m/s].
        xs_ref: reference states (N+1, 6) (only the first N are used).
        us_ref: reference inputs (N, 3).
        gains: feedback gains (N, 3, 6) (input units per state unit).
        u_max: input limits (3,) (> 0).
        dt, params, model, substeps: as in :func:`discrete_step`.
        divergence_box: optional (q_lo (3,), q_hi (3,)): once q leaves it (or x is not finite), the
            rollout stops integrating and the remaining states and inputs are NaN.

    Returns:
        States (N+1, 6) and the applied inputs (N, 3); re-simulating those inputs with :func:`rollout`
        reproduces the states.
    """
    _check_dt(dt, substeps)
    xr = np.asarray(xs_ref, dtype=float)
    ur = np.asarray(us_ref, dtype=float)
    kg = np.asarray(gains, dtype=float)
    um = np.asarray(u_max, dtype=float).reshape(-1)
    n = ur.shape[0]
    if ur.shape != (n, 3) or xr.shape[0] < n or xr.shape[1:] != (6,) or kg.shape != (n, 3, 6):
        raise ValueError(
            f"closed_loop_rollout needs xs_ref (N+1, 6), us_ref (N, 3), gains (N, 3, 6); got "
            f"{xr.shape}, {ur.shape}, {kg.shape}"
        )
    if um.shape != (3,) or not np.all(um > 0):
        raise ValueError(f"u_max must be 3 limits > 0, got {u_max!r}")
    x = np.array(x0, dtype=float)
    if x.shape != (6,):
        raise ValueError(f"x0 must have shape (6,), got {x.shape}")
    if divergence_box is None:
        lo3, hi3 = [-np.inf] * 3, [np.inf] * 3
    else:
        lo3, hi3 = (np.asarray(v, dtype=float).reshape(3).tolist() for v in divergence_box)
    torque = check_model(model) in TORQUE_MODELS
    if torque:
        fast = _closed_loop_casadi(x, xr, ur, kg, um, dt, params, model, substeps, lo3, hi3)
        if fast is not None:
            return fast
    k = torque_constants(params, model) if torque else None
    h = dt / substeps
    xl = x.tolist()
    xrl, url, kgl, uml = xr.tolist(), ur.tolist(), kg.tolist(), um.tolist()
    out_x = np.empty((n + 1, 6))
    out_u = np.empty((n, 3))
    out_x[0] = x
    nan6 = [math.nan] * 6
    for i in range(n):
        ref, gi = xrl[i], kgl[i]
        dx = [a - b for a, b in zip(xl, ref, strict=True)]
        u = []
        for j in range(3):
            row = gi[j]
            v = url[i][j] + sum(row[m] * dx[m] for m in range(6))
            u.append(v if v != v else min(max(v, -uml[j]), uml[j]))  # NaN stays NaN (as np.clip)
        q = xl[:3]
        if not all(map(math.isfinite, xl)) or any(q[m] < lo3[m] or q[m] > hi3[m] for m in range(3)):
            xl = nan6
        else:
            nxt = rk4_scalar(xl, u, h, int(substeps), k) if k is not None else None
            if nxt is None:
                with np.errstate(over="ignore", invalid="ignore"):
                    nxt = discrete_step(np.array(xl), np.array(u), dt, params, model, substeps).tolist()
            xl = nxt
        out_x[i + 1] = xl
        out_u[i] = u
    return out_x, out_u


def _closed_loop_casadi(
    x0: FloatArray, xr: FloatArray, ur: FloatArray, kg: FloatArray, um: FloatArray, dt: float,
    params: BoomParams, model: str, substeps: int, lo3: list[float], hi3: list[float],
) -> tuple[FloatArray, FloatArray] | None:  # fmt: skip
    """:func:`closed_loop_rollout` of a torque model in one CasADi call (the float loop's arithmetic,
    :mod:`reachboom_gym.model.casadi_maps`), with the float loop's divergence box applied afterwards;
    None (run the float loop) on non-finite inputs or a non-finite state inside the box."""
    n = ur.shape[0]
    if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(xr[:n])) and np.all(np.isfinite(ur))
            and np.all(np.isfinite(kg))):  # fmt: skip
        return None
    xs, us, _, mass = rk4_maps(params, model, dt, int(substeps)).closed_loop(x0, xr, ur, kg, um)
    q = xs[:n, :3]
    with np.errstate(invalid="ignore"):
        bad = ~np.all(np.isfinite(xs[:n]), axis=1) | np.any((q < lo3) | (q > hi3), axis=1)
    first = int(np.argmax(bad)) if np.any(bad) else n  # the loop stops integrating from x_first
    if not (np.all(np.isfinite(xs[: first + 1])) and np.all(mass[:first] > 0.0)):
        return None  # a step inside the box left the finite numbers or met a mass matrix <= 0
    xs[first + 1 :] = np.nan
    us[first + 1 :] = np.nan
    return xs, us
