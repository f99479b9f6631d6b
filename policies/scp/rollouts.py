"""Rollouts and initial guesses: TV-LQR closed-loop rollouts about a plan, and the first iterate.

A closed-loop rollout about a plan (x*, u*) applies u_k = clip(u*_k + K_k (x_k - x*_k)) to the nonlinear
f_d; its states and inputs re-simulate exactly. The torque models need it: the gravity-loaded boom is
open-loop unstable, and over the paper task's 10 s the RK4 map amplifies a 1e-10 defect by ~1e10 (mars)
to ~1e14 (earth).
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from policies.scp.config import FEEDBACK_Q
from policies.scp.problem import FloatArray, Problem
from reachboom_gym.model import closed_loop_rollout, coriolis, gravity_torque, mass_diagonal


def tvlqr_gains(problem: Problem, a: FloatArray, b: FloatArray) -> FloatArray:
    """TV-LQR gains (N, 3, 6) for A (N, 6, 6), B (N, 6, 3): terminal P, input R and stage weights
    :data:`FEEDBACK_Q` in single shooting (the cost's Q, 2e-4 on the boom speed, tracks too loosely),
    else the cost's Q. The backward Riccati recursion runs in one CasADi call (:func:`_riccati`)."""
    c = problem.config
    n = c.N
    q = tuple(float(v) for v in (FEEDBACK_Q if c.feedback_rollout else c.Q))
    fn = _riccati(q, tuple(float(v) for v in problem.r), n)
    ar, br = a[::-1], b[::-1]  # the recursion runs k = N-1 .. 0: reversed, as mapaccum runs forward
    _, gains = fn(
        np.diag(problem.p), ar.transpose(1, 0, 2).reshape(6, -1), br.transpose(1, 0, 2).reshape(6, -1)
    )
    out = np.array(gains).reshape(3, n, 6).transpose(1, 0, 2)[::-1]
    return np.ascontiguousarray(out)


@lru_cache(maxsize=16)
def _riccati(q: tuple[float, ...], r: tuple[float, ...], n: int) -> ca.Function:
    """The Riccati recursion over n stages as a CasADi ``mapaccum``: (S_N (6, 6), [A_k] (6, 6n),
    [B_k] (6, 3n), both in backward order) -> (S_0, [K_k] (3, 6n)), with one stage
    K = -(R + B^T S B)^-1 B^T S A, S <- Q + A^T S (A + B K), symmetrized. 3x faster than the same
    loop of numpy calls (~2.5 ms for N = 100)."""
    s, a, b = ca.SX.sym("s", 6, 6), ca.SX.sym("a", 6, 6), ca.SX.sym("b", 6, 3)
    bs = b.T @ s
    k = -ca.solve(ca.diag(ca.DM(r)) + bs @ b, bs @ a)
    s_next = ca.diag(ca.DM(q)) + a.T @ s @ (a + b @ k)
    stage = ca.Function("riccati_stage", [s, a, b], [0.5 * (s_next + s_next.T), k])
    return stage.mapaccum("riccati", n, [0], [0])


def closed_loop(
    problem: Problem, xs: FloatArray, us: FloatArray, gains: FloatArray, x0: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Closed-loop nonlinear rollout from x0 (6,) about (xs (N+1, 6), us (N, 3)) with gains (N, 3, 6):
    states (N+1, 6) and applied inputs (N, 3); NaN from where it left a box 3x the joint ranges."""
    c = problem.config
    lo, hi = np.asarray(c.params.q_min), np.asarray(c.params.q_max)
    span = hi - lo
    return closed_loop_rollout(
        x0, xs, us, gains, problem.u_max, c.dt, c.params, c.dynamics, c.substeps,
        divergence_box=(lo - span, hi + span),
    )  # fmt: skip


def feedback_rollout(
    problem: Problem,
    xs: FloatArray,
    us: FloatArray,
    x0: FloatArray,
    ab: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Closed-loop rollout from x0 about a plan with TV-LQR gains from ``ab`` = (A, B) (default: the
    linearization about the plan): states (N+1, 6), applied inputs (N, 3) and the gains (N, 3, 6)."""
    a, b = ab if ab is not None else problem.linearize(xs, us)[:2]
    gains = tvlqr_gains(problem, a, b)
    return (*closed_loop(problem, xs, us, gains, x0), gains)


def initial_guess(problem: Problem, x0: FloatArray, x_goal: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The first iterate, states (N+1, 6) and inputs (N, 3), both dynamically feasible: the zero-input
    rollout from x0 (``accel``) or :func:`inverse_dynamics_guess` (torque models)."""
    if problem.config.torque:
        return inverse_dynamics_guess(problem, x0, x_goal)
    us = np.zeros((problem.config.N, 3))
    return problem.rollout(x0, us), us


def inverse_dynamics_guess(
    problem: Problem, x0: FloatArray, x_goal: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """A quintic rest-to-rest joint path x0 -> x_goal and its inverse-dynamics inputs, made consistent.

    The quintic is timed so its peak speed is 80 % of ``qd_max`` (at least half, at most the whole
    horizon); its inputs u = M qdd + C + G (torque models; qdd for ``accel``) are clipped to the QP's
    bound, then the TV-LQR closed-loop rollout about the path makes states and inputs agree exactly.
    Returns states (N+1, 6) and inputs (N, 3).
    """
    c = problem.config
    horizon = c.N * c.dt
    dq = x_goal[:3] - x0[:3]
    t_move = float(np.max(1.875 * np.abs(dq) / (0.8 * np.asarray(c.params.qd_max))))
    t_move = min(max(t_move, 0.5 * horizon), horizon)
    t = np.minimum(np.arange(c.N + 1) * c.dt / t_move, 1.0)[:, None]
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    sd = (30 * t**2 - 60 * t**3 + 30 * t**4) / t_move
    sdd = (60 * t - 180 * t**2 + 120 * t**3) / t_move**2
    q, qd, qdd = x0[:3] + s * dq, sd * dq, sdd * dq
    xs = np.concatenate((q, qd), axis=1)
    us = qdd[:-1]
    if c.torque:
        us = mass_diagonal(q[:-1], c.params, c.dynamics) * qdd[:-1] + gravity_torque(q[:-1], c.params)
        if c.dynamics == "lagrangian":
            us = us + coriolis(xs[:-1], c.params, c.dynamics)
    us = np.clip(us, -problem.u_bound, problem.u_bound)
    xr, ur, _ = feedback_rollout(problem, xs, us, x0)
    return xr, ur
