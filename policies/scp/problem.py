"""The nonlinear problem of one (resolved) :class:`ScpConfig`: f_d, J, the limits and the SCvx merit.

The merit is the penalized cost SCvx compares with its convex model::

    J~ = J + lambda sum |x_{k+1} - f_d(x_k, u_k)|_1 + w_s (sum max(0, g) + violations of the true limits)
           + w_m (the same over the backed-off limits: the back-off band, charged lightly)

where the subproblem charges exactly the same terms on its linearization (soft rows), so model and merit
agree at the iterate. Everything here is stateless: the per-call back-offs come in as arguments.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from policies.scp.config import LIMIT_MARGIN, MARGIN_WEIGHT, ROLLOUT_MARGIN, SLACK_WEIGHT_ROLLOUT, ScpConfig
from reachboom_gym.model import linearize, mass_diagonal, rollout
from reachboom_gym.model.casadi_maps import rk4_maps
from reachboom_gym.model.discretize import accel_matrices, discrete_step

FloatArray = NDArray[np.float64]
Limits = tuple[FloatArray, FloatArray]  # lower, upper state limits (6,) each


class Problem:
    """f_d, J, limits and merit of a resolved config (``config.resolved()``); build once per planner."""

    def __init__(self, config: ScpConfig) -> None:
        c = self.config = config
        self.p, self.q, self.r = (np.asarray(v, dtype=float) for v in (c.P, c.Q, c.R))
        self.u_max = np.asarray(c.u_max, dtype=float)
        self.u_bound = (1.0 - LIMIT_MARGIN) * self.u_max  # the QP's actuator bound
        qd = np.asarray(c.params.qd_max, dtype=float) if c.speed_limits else np.full(3, np.inf)
        self.x_true: Limits = (np.concatenate((c.params.q_min, -qd)), np.concatenate((c.params.q_max, qd)))
        lo, hi = self.x_true
        self.finite = np.isfinite(lo) & np.isfinite(hi)
        self.half = 0.5 * (np.where(self.finite, hi, 0.0) - np.where(self.finite, lo, 0.0))
        #: single shooting (feedback rollouts) with virtual control: the state limits are soft rows
        self.soft_limits = bool(c.feedback_rollout and c.virtual_control)
        self.vc_weight = math.inf if c.virtual_control_weight is None else float(c.virtual_control_weight)
        self.slack_weight = SLACK_WEIGHT_ROLLOUT if c.feedback_rollout else self.vc_weight
        self.initial_backoff = (ROLLOUT_MARGIN if self.soft_limits else LIMIT_MARGIN) * self.half

    # ----------------------------------------------------------------- dynamics and cost
    def rollout(self, x0: FloatArray, us: FloatArray) -> FloatArray:
        """Open-loop states (N+1, 6) of inputs (N, 3) from x0 (6,)."""
        c = self.config
        return rollout(x0, us, c.dt, c.params, c.dynamics, c.substeps)

    def linearize(self, xs: FloatArray, us: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """A (N, 6, 6), B (N, 6, 3), c (N, 6) of f_d about (xs[:-1], us) (exact RK4 Jacobians)."""
        c = self.config
        if c.dynamics == "accel":
            a, b = accel_matrices(c.dt)
            n = us.shape[0]
            return np.broadcast_to(a, (n, 6, 6)), np.broadcast_to(b, (n, 6, 3)), np.zeros((n, 6))
        return linearize(xs[:-1], us, c.dt, c.params, c.dynamics, c.substeps)

    def dynamics_defect(self, xs: FloatArray, us: FloatArray) -> FloatArray:
        """x_{k+1} - f_d(x_k, u_k), (N, 6): for torque models f_d in one CasADi call, the arithmetic of
        the rollouts (so a rollout's defect is exactly 0), else (or if not finite) batched numpy."""
        c = self.config
        if c.torque and np.all(np.isfinite(xs)) and np.all(np.isfinite(us)):
            f = rk4_maps(c.params, c.dynamics, c.dt, c.substeps).steps(xs[:-1], us)
            if f is not None:
                return xs[1:] - f
        return xs[1:] - discrete_step(xs[:-1], us, c.dt, c.params, c.dynamics, c.substeps)

    def stage_weights(self, arrival_step: int | None) -> FloatArray:
        """State-weight diagonals (N+1, 6): Q for k < arrival_step, P from there on (None: k = N)."""
        n = self.config.N
        k = n if arrival_step is None else int(arrival_step)
        if not 1 <= k <= n:
            raise ValueError(f"arrival_step must be an integer in [1, N = {n}] or None, got {arrival_step!r}")
        wx = np.tile(self.q, (n + 1, 1))
        wx[k:] = self.p
        return wx

    def cost(self, xs: FloatArray, us: FloatArray, x_goal: FloatArray, weights: FloatArray) -> float:
        """J with stage weights (N+1, 6) (the paper's J for ``stage_weights(None)``)."""
        return float(np.sum(weights * (xs - x_goal) ** 2) + np.sum(self.r * us**2))

    def input_scale(self, xs: FloatArray) -> FloatArray | float:
        """Per-input trust-region scale (N, 3): M_ii(q_k) / dt for torque models (1 for accel).

        A torque step dtau moves qd by dtau dt / M_ii in one period, so the input radius is the torque
        that moves the joint speed by the state radius (the theta1 inertia varies ~50x with the pose).
        """
        c = self.config
        return mass_diagonal(xs[:-1, :3], c.params, c.dynamics) / c.dt if c.torque else 1.0

    # ----------------------------------------------------------------- limits and constraints
    def qp_limits(self, backoff: FloatArray) -> Limits:
        """The QP's state limits: the true ones moved inwards by ``backoff`` (6,) where finite."""
        lo, hi = self.x_true
        return np.where(self.finite, lo + backoff, lo), np.where(self.finite, hi - backoff, hi)

    def constraints(self, xs: FloatArray, us: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The extra constraints at (xs (N+1, 6), us (N, 3)): g (N+1, m), dg/dx (N+1, m, 6), dg/du."""
        n = self.config.N
        ue = np.vstack((us, us[-1:]))
        out: list[tuple[FloatArray, ...]] = [
            (np.zeros((n + 1, 0)), np.zeros((n + 1, 0, 6)), np.zeros((n + 1, 0, 3)))
        ]
        for con in self.config.constraints:
            g, gx, gu = (np.asarray(v, dtype=float) for v in con.evaluate(xs, ue))
            m = g.shape[1] if g.ndim == 2 else -1
            if g.shape != (n + 1, m) or gx.shape != (n + 1, m, 6) or gu.shape != (n + 1, m, 3):
                raise ValueError(
                    f"constraint {con.name!r} must return g (N+1, m), dg/dx (N+1, m, 6), dg/du (N+1, m, 3) "
                    f"with N = {n}; got {g.shape}, {gx.shape}, {gu.shape}"
                )
            out.append((g, gx, gu))
        g, gx, gu = (np.concatenate(parts, axis=1) for parts in zip(*out, strict=True))
        return g, gx, gu

    def constraint_values(self, xs: FloatArray, us: FloatArray) -> dict[str, float]:
        """Largest value over the trajectory of each limit and constraint (<= 0 safe), by name."""
        c = self.config
        out: dict[str, float] = {
            "u_max": float(np.max(np.abs(us) - self.u_max)),
            "q_range": float(max(np.max(xs[:, :3] - c.params.q_max), np.max(c.params.q_min - xs[:, :3]))),
        }
        if c.speed_limits:
            out["qd_max"] = float(np.max(np.abs(xs[:, 3:]) - np.asarray(c.params.qd_max)))
        ue = np.vstack((us, us[-1:]))
        for con in c.constraints:
            g = np.asarray(con.evaluate(xs, ue)[0], float)
            out[con.name] = float(np.max(g)) if g.size else float("-inf")
        return out

    def soft_side(self, xs: FloatArray, qp: Limits) -> NDArray[np.bool_]:
        """(N+1, 6): True where the iterate is nearer the upper state limit (that side's row is soft)."""
        fin = np.isfinite(qp[0]) & np.isfinite(qp[1])
        mid = 0.5 * (np.where(fin, qp[0], 0.0) + np.where(fin, qp[1], 0.0))
        return np.broadcast_to(xs >= mid, xs.shape)

    def soft_rows(self, xs: FloatArray, qp: Limits) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The state limits as rows g = +-(x_i - limit) <= 0 on the side the iterate is nearer (the far
        side stays a hard bound): 6 at the true limits, then 6 at the backed-off ones, (N+1, 12, .).

        A rollout iterate can sit a hair beyond a limit the plan rides; as a hard bound the QP had to
        jump back with virtual control the merit did not charge, and the ratio test rejected every step.
        An infinite limit gives an empty row (-1 <= 0)."""
        upper = self.soft_side(xs, qp)
        sign = np.where(upper, 1.0, -1.0)
        gs, gxs = [], []
        idx = np.arange(6)
        for lo, hi in (self.x_true, qp):
            lim = np.where(upper, hi, lo)
            fin = np.isfinite(lim)
            gs.append(np.where(fin, sign * (xs - np.where(fin, lim, 0.0)), -1.0))
            gx = np.zeros((xs.shape[0], 6, 6))
            gx[:, idx, idx] = np.where(fin, sign, 0.0)
            gxs.append(gx)
        return np.concatenate(gs, 1), np.concatenate(gxs, 1), np.zeros((xs.shape[0], 12, 3))

    def bound_violations(self, xs: FloatArray, qp: Limits) -> tuple[float, float]:
        """Sums over the trajectory of the violations of the true and of the QP's state limits."""
        (lo, hi), (qlo, qhi) = self.x_true, qp
        true = np.maximum(xs - hi, 0.0) + np.maximum(lo - xs, 0.0)
        band = np.maximum(xs - qhi, 0.0) + np.maximum(qlo - xs, 0.0)
        return float(np.sum(true)), float(np.sum(band))

    def violation(self, xs: FloatArray, us: FloatArray, qp: Limits) -> float:
        """Sum of the violations of the true state limits and of the extra constraints."""
        total = self.bound_violations(xs, qp)[0]
        if self.config.constraints:
            total += float(np.sum(np.maximum(self.constraints(xs, us)[0], 0.0)))
        return total

    def merit(
        self, xs: FloatArray, us: FloatArray, x_goal: FloatArray, weights: FloatArray, slack_weight: float,
        qp: Limits, g_backoff: FloatArray | None,
    ) -> float:  # fmt: skip
        """The SCvx merit J~ (module docstring) of a trajectory; inf if it diverged."""
        c = self.config
        if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(us))):
            return float("inf")
        j = self.cost(xs, us, x_goal, weights)
        if c.virtual_control:
            j += self.vc_weight * float(np.sum(np.abs(self.dynamics_defect(xs, us))))
        if c.constraints:
            g = self.constraints(xs, us)[0]
            j += slack_weight * float(np.sum(np.maximum(g, 0.0)))
            if g_backoff is not None:
                j += MARGIN_WEIGHT * float(np.sum(np.maximum(g + g_backoff, 0.0)))
        if self.soft_limits:
            v_true, v_band = self.bound_violations(xs, qp)
            j += slack_weight * v_true + MARGIN_WEIGHT * v_band
        elif c.feedback_rollout:  # a rollout may leave the state limits the QP held
            lo, hi = self.x_true
            j += slack_weight * float(np.sum(np.maximum(xs[1:] - hi, 0.0) + np.maximum(lo - xs[1:], 0.0)))
        return j if np.isfinite(j) else float("inf")
