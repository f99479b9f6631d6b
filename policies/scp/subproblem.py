"""The convex subproblem: its data (:class:`Subproblem`), its assembly about an iterate, the fast backend.

Every backend (:class:`QPBackend` here, :class:`~policies.scp.cvxpy_ref.CvxpyBackend`) solves exactly
the problem a :class:`Subproblem` states, so the cvxpy reference expresses everything the fast path does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from policies.scp.config import MARGIN_WEIGHT
from policies.scp.problem import FloatArray, Limits, Problem
from policies.scp.qp import SparseScpQP
from reachboom_gym.model import linearize
from reachboom_gym.model.discretize import accel_matrices
from reachboom_gym.model.dynamics import _torque_qdd_jac


@dataclass(frozen=True)
class Subproblem:
    """One convex subproblem about the iterate (xs (N+1, 6), us (N, 3))::

        minimize  s J(x, u) + (1 - s) grad J(xs, us) . (x, u) + lambda |v|_1 + sum_rows w_i s_i
                  + 1/2 sum_k dz_k^T H_k dz_k,     dz_k = (x_k - xs_k, u_k - us_k),  s = model_scale
        s.t.      x_0 = x0,  x_{k+1} = A_k x_k + B_k u_k + c_k + v_k,
                  Gx_k x_k + Gu_k u_k - s_k <= rhs_k,  s >= 0,  lo <= (x, u) <= hi

    J uses the stage weights (N+1, 6) and the config's R. v exists only for a finite lambda, the slacks
    only with v. Bounds lo, hi stack x (6 (N+1)) then u (3 N), SI units; ``clean`` (m,) marks the rows
    whose slack counts as a violation (not the back-off band rows).
    """

    xs: FloatArray
    us: FloatArray
    x0: FloatArray
    x_goal: FloatArray
    weights: FloatArray
    a: FloatArray
    b: FloatArray
    c: FloatArray
    gx: FloatArray
    gu: FloatArray
    rhs: FloatArray
    lo: FloatArray
    hi: FloatArray
    vc_weight: float
    slack_weights: FloatArray
    clean: NDArray[np.bool_]
    blocks: FloatArray | None
    model_scale: float


@dataclass(frozen=True)
class SubSolution:
    """A backend's answer: status (``solved``, ``infeasible``, ``failed``), states (N+1, 6), inputs
    (N, 3), |v|_1, slacks (N+1, m), the dynamics rows' multipliers lambda_{k+1} (N, 6) (None if the
    backend has none), solve time s."""

    status: str
    xs: FloatArray
    us: FloatArray
    v_abs: float
    slacks: FloatArray
    duals: FloatArray | None
    time: float


def model_value(problem: Problem, sub: Subproblem, sol: SubSolution) -> tuple[float, float]:
    """The convex model L at a solution (its objective up to a constant, in the merit's terms) and its
    violation |v|_1 + |s|_1 over the ``clean`` rows."""
    lin = problem.cost(sol.xs, sol.us, sub.x_goal, sub.weights)
    if np.isfinite(sub.vc_weight):  # (no virtual control: no slacks either, every row is hard)
        lin += sub.vc_weight * sol.v_abs + float(np.sum(sol.slacks @ sub.slack_weights))
    dx, du = sol.xs - sub.xs, sol.us - sub.us
    if sub.blocks is not None:
        dz = np.concatenate((dx[:-1], du), axis=1)
        lin += 0.5 * float(np.einsum("ki,kij,kj->", dz, sub.blocks, dz))
    if sub.model_scale < 1.0:
        lin -= (1.0 - sub.model_scale) * float(np.sum(sub.weights * dx**2) + np.sum(problem.r * du**2))
    return lin, sol.v_abs + float(np.sum(sol.slacks[:, sub.clean]))


#: How :func:`lagrangian_hessian` differentiates f_d twice (docs/scp_design.md has the measurements):
#: ``exact`` forward differences of the exact Jacobians of f_d (9 N perturbed points through every
#: substep), ``coarse`` the same of one RK4 step over dt, ``taylor`` of the second-order Taylor map
#: x+ = [q + dt qd + dt^2/2 qdd, qd + dt qdd] (one batched qdd Jacobian).
HESSIAN_METHODS: tuple[str, ...] = ("exact", "coarse", "taylor")
HESSIAN_METHOD = "coarse"


def lagrangian_hessian(
    problem: Problem,
    xs: FloatArray,
    us: FloatArray,
    ab: tuple[FloatArray, FloatArray],
    duals: FloatArray | None,
    method: str | None = None,
) -> FloatArray:
    """PSD stage blocks (N, 9, 9) of sum_i lambda_{k+1,i} d2 f_d,i / dz_k^2, z_k = (x_k, u_k).

    lambda: the previous subproblem's multipliers of its dynamics rows (bounded by lambda; an open-loop
    costate recursion blows up on the unstable boom); none (zero blocks) before the first solve. The
    second derivatives are forward differences of Jacobians (:data:`HESSIAN_METHOD`, ``method``
    overrides it); each block is projected onto the PSD cone so the subproblem stays convex.
    """
    c = problem.config
    n = c.N
    method = HESSIAN_METHOD if method is None else method
    if method not in HESSIAN_METHODS:
        raise ValueError(f"unknown Hessian method {method!r}; accepted: {list(HESSIAN_METHODS)}")
    if duals is None or not np.all(np.isfinite(duals)):
        return np.zeros((n, 9, 9))
    z = np.concatenate((xs[:-1], us), axis=1)  # (N, 9)
    eps = 1e-6 * np.maximum(1.0, np.abs(z))
    zp = np.repeat(z[:, None, :], 10, axis=1)  # (N, base + 9 perturbations, 9)
    zp[:, 1 + np.arange(9), np.arange(9)] += eps
    if method == "taylor" and c.torque:
        qdd, dq, inv_m = _torque_qdd_jac(zp[..., :6], zp[..., 6:], c.params, c.dynamics)
        jq = np.concatenate((dq, np.zeros(dq.shape[:-1] + (3,))), axis=-1)  # d qdd / dz, (N, 10, 3, 9)
        jq[..., np.arange(3), 6 + np.arange(3)] = inv_m
        w = c.dt * duals[:, 3:] + 0.5 * c.dt**2 * duals[:, :3]  # (N, 3)
        g = np.einsum("kr,kjrc->kjc", w, jq)
    else:
        if method == "exact":
            ap, bp, _ = linearize(zp[:, 1:, :6].reshape(-1, 6), zp[:, 1:, 6:].reshape(-1, 3), c.dt, c.params,
                                  c.dynamics, c.substeps)  # fmt: skip
            jp = np.concatenate((ap, bp), axis=2).reshape(n, 9, 6, 9)
            j0 = np.concatenate(ab, axis=2)[:, None]  # (N, 1, 6, 9)
        else:
            ap, bp, _ = linearize(zp[..., :6].reshape(-1, 6), zp[..., 6:].reshape(-1, 3), c.dt, c.params,
                                  c.dynamics, 1)  # fmt: skip
            jall = np.concatenate((ap, bp), axis=2).reshape(n, 10, 6, 9)
            j0, jp = jall[:, :1], jall[:, 1:]
        g = np.einsum("kr,kjrc->kjc", duals, np.concatenate((j0, jp), axis=1))
    hess = (g[:, 1:] - g[:, :1]) / eps[:, :, None]
    hess = 0.5 * (hess + np.swapaxes(hess, 1, 2))
    ev, vec = np.linalg.eigh(hess)
    return np.einsum("kij,kj,klj->kil", vec, np.maximum(ev, 0.0), vec)


def constraint_rows(
    problem: Problem, xs: FloatArray, us: FloatArray, qp: Limits, g_backoff: FloatArray | None
) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """The linearized rows about the iterate: the extra constraints, their back-off copies (if any),
    the soft state limits (if on): g, Gx, Gu (N+1, m, .) and the number of extra-constraint rows."""
    g, gx, gu = problem.constraints(xs, us)
    mc = g.shape[1]
    parts = [(g, gx, gu)]
    if g_backoff is not None:  # the same rows backed off (charged at MARGIN_WEIGHT)
        parts.append((g + g_backoff, gx, gu))
    if problem.soft_limits:
        parts.append(problem.soft_rows(xs, qp))
    g, gx, gu = (np.concatenate(p, axis=1) for p in zip(*parts, strict=True))
    return g, gx, gu, mc


def bounds(
    problem: Problem, xs: FloatArray, us: FloatArray, radius: float, qp: Limits
) -> tuple[FloatArray, FloatArray]:
    """Variable bounds (lo, hi) on (x, u): the infinity-norm trust region (inputs scaled by
    :meth:`Problem.input_scale`) intersected with the limits. With soft state limits the near side of
    each is a soft row and the far side a hard bound widened to contain the iterate (a rollout may sit
    a hair beyond it; the zero step stays feasible); else the centre is clipped into the limits."""
    xmin, xmax = qp
    if problem.soft_limits:
        upper = problem.soft_side(xs, qp)
        xlo = np.where(upper, np.maximum(xs - radius, np.minimum(xmin, xs)), xs - radius)
        xhi = np.where(upper, xs + radius, np.minimum(xs + radius, np.maximum(xmax, xs)))
        ub, uc = np.maximum(problem.u_bound, np.abs(us)), us
    else:
        ub, uc = np.broadcast_to(problem.u_bound, us.shape), np.clip(us, -problem.u_bound, problem.u_bound)
        xc = np.clip(xs, xmin, xmax)
        xlo, xhi = np.maximum(xc - radius, xmin), np.minimum(xc + radius, xmax)
    xlo[0], xhi[0] = -np.inf, np.inf  # x_0 is pinned by an equality row
    ru = radius * problem.input_scale(xs)
    ulo, uhi = np.maximum(uc - ru, -ub), np.minimum(uc + ru, ub)
    return np.concatenate((xlo.ravel(), ulo.ravel())), np.concatenate((xhi.ravel(), uhi.ravel()))


def slack_weights(
    problem: Problem, m: int, mc: int, backoff_rows: bool, weight: float
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Per-row slack weights (m,) and the rows whose slack is a violation: the back-off band rows (the
    extra constraints' copies and the last 6 soft rows) are charged :data:`MARGIN_WEIGHT` and are clean."""
    w = np.full(m, weight)
    band = np.zeros(m, bool)
    if backoff_rows:
        band[mc : 2 * mc] = True
    if problem.soft_limits:
        band[m - 6 :] = True
    w[band] = MARGIN_WEIGHT
    return w, ~band


class QPBackend:
    """The fast path: a :class:`~policies.scp.qp.SparseScpQP` built once for m rows per stage.

    Its unknowns are deviations from the goal (dx_k = x_k - x_g), so the QP's objective is J itself and
    the solver's tolerances act on J (no large constant x_g^T P x_g to cancel).
    """

    def __init__(self, problem: Problem, m: int, blocks: bool) -> None:
        c = problem.config
        self.problem, self.m = problem, m
        if c.dynamics == "accel":
            am, bm = (v != 0 for v in accel_matrices(c.dt))
        else:
            am, bm = np.ones((6, 6), bool), np.ones((6, 3), bool)
        g_mask = np.ones((m, 9), bool)
        if problem.soft_limits:  # the soft state-limit rows (the last 12) touch one state each
            g_mask[m - 12 :] = False
            g_mask[m - 12 :, :6] = np.vstack((np.eye(6, dtype=bool),) * 2)
        self.qp = SparseScpQP(
            c.N, m, c.virtual_control, am, bm, g_mask, blocks, c.solver, float(c.solver_eps or 1e-9)
        )
        self.last_z: FloatArray | None = None  # OSQP's warm start

    def solve(self, sub: Subproblem) -> SubSolution:
        """Solve ``sub`` (see :class:`Subproblem`)."""
        qp, n, xg = self.qp, self.problem.config.N, sub.x_goal
        qp.set_dynamics(sub.a, sub.b, sub.c + np.einsum("kij,j->ki", sub.a, xg) - xg, sub.x0 - xg)
        qp.set_constraints(sub.gx, sub.gu, sub.rhs - np.einsum("kmi,i->km", sub.gx, xg))
        shift = np.concatenate((np.tile(xg, n + 1), np.zeros(qp.nu)))
        h, hd = np.zeros(qp.n), np.zeros(qp.n)
        h[qp.ivp : qp.is_] = sub.vc_weight if qp.nv else 0.0
        h[qp.is_ :] = np.tile(sub.slack_weights, n + 1) if qp.ns else 0.0
        hd[: qp.nx] = 2 * sub.weights.ravel()
        hd[qp.iu : qp.iu + qp.nu] = 2 * np.tile(self.problem.r, n)
        zbar = np.concatenate(((sub.xs - xg).ravel(), sub.us.ravel()))  # the iterate, QP coordinates
        k = qp.nx + qp.nu
        if sub.model_scale < 1.0:  # the cost's curvature scaled, its gradient at the iterate exact
            h[:k] += (1.0 - sub.model_scale) * hd[:k] * zbar
            hd[:k] *= sub.model_scale
        if sub.blocks is not None:
            hz = np.einsum("kij,kj->ki", sub.blocks, np.concatenate((sub.xs[:-1] - xg, sub.us), axis=1))
            h[: qp.nx - 6] -= hz[:, :6].ravel()
            h[qp.iu : k] -= hz[:, 6:].ravel()
        qp.set_cost(hd, h, sub.blocks)
        qp.set_bounds(sub.lo - shift, sub.hi - shift)
        warm = self.last_z if qp.solver == "osqp" and self.last_z is not None else None
        sol = qp.solve(warm)
        if sol.status != "solved":
            return SubSolution(
                sol.status, sub.xs, sub.us, float("nan"), np.zeros((n + 1, 0)), None, sol.solve_time
            )
        z = self.last_z = sol.z
        xs = z[: qp.nx].reshape(n + 1, 6) + xg
        xs[0] = sub.x0  # pinned by an equality; remove the solver's round-off
        slacks = z[qp.is_ :].reshape(n + 1, self.m) if qp.ns else np.zeros((n + 1, self.m))
        duals = -qp.last_y[6:].reshape(n, 6) if qp.solver == "piqp" and qp.last_y is not None else None
        us, v_abs = z[qp.iu : k].reshape(n, 3), float(np.sum(z[qp.ivp : qp.is_]))
        return SubSolution("solved", xs, us, v_abs, slacks, duals, sol.solve_time)
