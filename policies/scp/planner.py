"""The SCP loop: :class:`SCPPlanner` (``plan`` as the named SCvx steps, ``rti_step`` for the MPC).

``plan`` per iteration: linearize about the iterate and assemble the subproblem; solve it (with the
tail aids, again with the affine term corrected by the solution's defect); roll it out in closed loop
(single shooting); evaluate the actual vs predicted decrease of the merit; accept or reject; update the
trust region; check stopping. Everything one call changes lives in a :class:`PlanState`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from policies.base import env_config
from policies.scp import config as cfg
from policies.scp import rollouts
from policies.scp.config import ScpConfig, ScpResult, check_fields
from policies.scp.problem import FloatArray, Limits, Problem
from policies.scp.subproblem import (
    QPBackend,
    Subproblem,
    SubSolution,
    bounds,
    constraint_rows,
    lagrangian_hessian,
    model_value,
    slack_weights,
)
from reachboom_gym.model import forward_kinematics, jacobian


@dataclass
class PlanState:
    """What one :meth:`SCPPlanner.plan` (or ``rti_step``) call changes, passed between its steps."""

    x0: FloatArray  # start (6,)
    x_goal: FloatArray  # goal (6,)
    weights: FloatArray  # stage state weights (N+1, 6) of this call
    xs: FloatArray  # the accepted iterate (N+1, 6) ...
    us: FloatArray  # ... and its inputs (N, 3)
    radius: float  # trust radius of the next subproblem
    cap: int  # iteration cap of this call
    slack_weight: float  # w_s of limits and constraints (raised at a stationary point beyond a limit)
    limits: Limits  # the QP's (backed-off) state limits
    g_backoff: FloatArray | None = None  # back-off (rows,) of the extra constraints' copies
    g_backoff_next: FloatArray | None = None  # ... measured on the last rollout
    merit: float = float("nan")  # J~ at the iterate (adaptive mode)
    gap: float = 0.0  # the last closed-loop rollout's distance from its QP solution (states)
    vnorm: float = 0.0  # |v|_1 + |s|_1 of the accepted subproblem
    j_prev: float = float("nan")
    hess_scale: float = 1.0  # scale of the second-order blocks (halved when over-curved)
    model_scale: float = 1.0  # scale of the whole model curvature (floor cfg.MODEL_SCALE_MIN)
    duals: FloatArray | None = None  # multipliers (N, 6) of the last solved subproblem's dynamics rows
    iteration: int = 0
    costs: list[float] = field(default_factory=list)
    radii: list[float] = field(default_factory=list)
    qp_times: list[float] = field(default_factory=list)
    trace: list[dict[str, float]] = field(default_factory=list)
    status: str = "max_iterations"
    message: str = ""
    gains: FloatArray | None = None  # TV-LQR gains (N, 3, 6) of the iterate's closed-loop rollout
    assessed: _Assessment | None = None  # the final iterate's limits and distance (computed once)


@dataclass(frozen=True)
class _Assessment:
    """Limits and goal distance of a plan: ``constraint_values``, the limits it exceeds and those it
    rides (:meth:`SCPPlanner._binding`), the end-effector distance from the goal (m) and speed (m/s)."""

    values: dict[str, float]
    beyond: tuple[str, ...]
    riding: tuple[str, ...]
    error: float
    speed: float


@dataclass
class _Step:
    """A candidate iterate: the subproblem's solution (xq, uq) and its closed-loop rollout (xs, us)."""

    xq: FloatArray
    uq: FloatArray
    xs: FloatArray
    us: FloatArray
    lin: float  # the convex model's value L at the (first) solution
    vnorm: float  # its |v|_1 + |s|_1
    step_tr: float  # the step's length in trust-region units
    step: float  # infinity norm of the move from the iterate (states and inputs)
    cost: float  # J of the candidate
    gains: FloatArray | None  # TV-LQR gains of its rollout
    merit: float = float("nan")
    predicted: float = float("nan")
    ratio: float = float("nan")


class SCPPlanner:
    """SCP trajectory planner (:mod:`policies.scp`); build once, call :meth:`plan` many times.

    Args:
        config: planner settings (``None`` fields take the model's defaults, :func:`model_defaults`).
        **overrides: :class:`ScpConfig` fields replaced in ``config``.
    """

    def __init__(self, config: ScpConfig | None = None, **overrides: Any) -> None:
        check_fields(overrides)
        self.config = replace(config or ScpConfig(), **overrides).resolved()
        c = self.config
        self.problem = Problem(c)
        adaptive_rollouts = bool(c.feedback_rollout and c.trust_region == "adaptive")
        self._aids = bool(c.tail_aids) and adaptive_rollouts  # the tail aids act in this loop only
        self._second_order = bool(c.feedback_rollout) and c.solver != "osqp"  # needs accurate duals
        # an exactly linear problem (accel, no extra constraints) is solved once the trust region is
        # inactive at the subproblem's solution (KKT); interior-point solvers only: ADMM is eps-accurate
        self._exact = c.dynamics == "accel" and not c.constraints and c.solver != "osqp"
        self._backends: dict[int, Any] = {}
        self._m_extra: int | None = None
        self._duals: FloatArray | None = None  # carried from one RTI step to the next
        self.last_trace: list[dict[str, float]] = []  # per-iteration record of the last adaptive plan

    @classmethod
    def from_env(cls, env: Any, preset: str = "safe", **overrides: Any) -> SCPPlanner:
        """A planner with the model, params, limits, dt, substeps, weights and goal tolerances of
        ``env.unwrapped.config``, the settings ``preset`` (``safe``: joint-speed limits on; ``paper``: the
        paper's problem, :data:`~policies.scp.config.PRESETS`) and ``overrides`` (ScpConfig fields)."""
        return cls(ScpConfig.from_env_config(env_config(env), preset, **overrides))

    # ----------------------------------------------------------------- public helpers
    def initial_guess(self, x0: FloatArray, x_goal: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The default first iterate (N+1, 6), (N, 3) (:func:`policies.scp.rollouts.initial_guess`)."""
        return rollouts.initial_guess(self.problem, x0, x_goal)

    def inverse_dynamics_guess(self, x0: FloatArray, x_goal: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The quintic inverse-dynamics guess (:func:`policies.scp.rollouts.inverse_dynamics_guess`)."""
        return rollouts.inverse_dynamics_guess(self.problem, x0, x_goal)

    def feedback_rollout(
        self,
        xs: FloatArray,
        us: FloatArray,
        x0: FloatArray | None = None,
        ab: tuple[FloatArray, FloatArray] | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """TV-LQR closed-loop rollout about a plan from x0 (default xs[0]): states (N+1, 6), inputs (N, 3)."""
        return rollouts.feedback_rollout(self.problem, xs, us, xs[0] if x0 is None else x0, ab)[:2]

    def dynamics_defect(self, xs: FloatArray, us: FloatArray) -> FloatArray:
        """x_{k+1} - f_d(x_k, u_k), (N, 6)."""
        return self.problem.dynamics_defect(xs, us)

    def constraint_values(self, xs: FloatArray, us: FloatArray) -> dict[str, float]:
        """Largest value of each limit and constraint over a plan (<= 0 safe), by name."""
        return self.problem.constraint_values(xs, us)

    # ----------------------------------------------------------------- the subproblem
    def subproblem(self, st: PlanState, vc_weight: float | None = None) -> Subproblem:
        """SCvx step 1: linearize f_d and the constraints about the iterate ``st.xs, st.us`` and assemble
        the convex subproblem in the trust region ``st.radius`` (``vc_weight``: this solve's lambda and
        slack weight instead of the config's)."""
        p = self.problem
        xs, us = st.xs, st.us
        a, b, cc = p.linearize(xs, us)
        g, gx, gu, mc = constraint_rows(p, xs, us, st.limits, st.g_backoff)
        ue = np.vstack((us, us[-1:]))
        rhs = -g + np.einsum("kmi,ki->km", gx, xs) + np.einsum("kmi,ki->km", gu, ue)
        lo, hi = bounds(p, xs, us, st.radius, st.limits)
        sw, clean = slack_weights(p, g.shape[1], mc, st.g_backoff is not None,
                                  st.slack_weight if vc_weight is None else vc_weight)  # fmt: skip
        blocks = None
        if self._second_order:
            blocks = st.model_scale * st.hess_scale * lagrangian_hessian(p, xs, us, (a, b), st.duals)
        lam = p.vc_weight if vc_weight is None else float(vc_weight)
        return Subproblem(xs, us, st.x0, st.x_goal, st.weights, a, b, cc, gx, gu, rhs, lo, hi, lam, sw, clean,
                          blocks, st.model_scale)  # fmt: skip

    def solve_subproblem(self, sub: Subproblem) -> SubSolution:
        """SCvx step 2: solve ``sub`` with the configured backend (built once per row count)."""
        m = sub.gx.shape[1]
        if m not in self._backends:
            c = self.config
            if c.solver in ("cvxpy", "cvxpy_rebuild"):
                from policies.scp.cvxpy_ref import CvxpyBackend

                self._backends[m] = CvxpyBackend(
                    self.problem, m, c.solver == "cvxpy_rebuild", self._second_order
                )
            else:
                self._backends[m] = QPBackend(self.problem, m, self._second_order)
        return self._backends[m].solve(sub)

    # ----------------------------------------------------------------- the loop
    def plan(
        self,
        x0: ArrayLike,
        x_goal: ArrayLike,
        initial: tuple[ArrayLike, ArrayLike] | None = None,
        max_iterations: int | None = None,
        trust_radius: float | None = None,
        arrival_step: int | None = None,
    ) -> ScpResult:
        """Plan from x0 (6,) to x_goal (6,), joint space [rad, rad, m, rad/s, rad/s, m/s].

        Args:
            initial: a guess (states (N+1, 6), inputs (N, 3)); its first state is replaced by x0.
                None: :meth:`initial_guess`.
            max_iterations: this call's cap (None: ``config.max_iterations``).
            trust_radius: this call's starting radius (e.g. the previous MPC step's
                ``next_trust_radius``); None: ``config.trust_radius``.
            arrival_step: stages k >= arrival_step get the terminal weight P (arrive and hold); None:
                only k = N (the paper's J). ``costs`` use these weights.

        Returns:
            An :class:`ScpResult`; only status ``converged`` is a finished plan: a settled plan that ends
            short of the goal is ``goal_not_reached``, one still beyond a limit ``infeasible`` (with
            ``final_error`` and ``binding`` saying how far and why).

        Raises:
            ValueError: a malformed argument, or x0's joint positions outside the joint range by more
                than 1e-6 of its half-range (within that, x0 is clamped into it). A joint cannot be
                beyond its stop: project a noisy measurement first (:class:`~policies.mpc.MPCPolicy`
                does).
        """
        t_start = time.perf_counter()
        st = self._start(x0, x_goal, initial, max_iterations, trust_radius, arrival_step, fresh=True)
        adaptive = self.config.trust_region == "adaptive"
        while st.iteration < st.cap:
            self._begin_iteration(st, adaptive)
            step = self._solve_step(st, self.subproblem(st))  # linearize, solve, roll out
            if step is None:
                break
            if adaptive and not self._ratio_test(st, step):  # actual vs predicted, radius, accept?
                if st.radius < cfg.TRUST_RADIUS_MIN:
                    st.status, st.message = "failed", f"trust region collapsed below {cfg.TRUST_RADIUS_MIN:g}"
                    break
                continue
            self._accept(st, step, adaptive)
            if self._converged(st, step, adaptive):
                break
        self.last_trace, self._duals = st.trace, st.duals
        if st.status == "converged":
            self._check_rollout(st)
        if st.status == "converged":
            self._check_goal(st)
        return self._result(st, t_start)

    def rti_step(
        self,
        x0: ArrayLike,
        x_goal: ArrayLike,
        initial: tuple[ArrayLike, ArrayLike],
        trust_radius: float | None = None,
        virtual_control_weight: float | None = None,
        arrival_step: int | None = None,
    ) -> ScpResult:
        """One real-time iteration (RTI, the MPC's warm step): linearize about ``initial`` (the shifted
        previous plan, (N+1, 6), (N, 3)), solve one subproblem, take its solution as is.

        No ratio test, no trust-region update, no rollout: status ``max_iterations`` (one iteration of an
        unfinished SCP), or ``infeasible`` / ``failed`` with ``initial`` returned. ``trust_radius``: the
        fixed radius (None: the config's); ``virtual_control_weight``: this step's lambda (None: the
        config's); x0, x_goal, arrival_step as in :meth:`plan`.
        """
        t_start = time.perf_counter()
        st = self._start(x0, x_goal, initial, 1, trust_radius, arrival_step, fresh=False)
        st.iteration, st.radii = 1, [st.radius]
        sub = self.subproblem(st, virtual_control_weight)
        sol = self.solve_subproblem(sub)
        st.qp_times.append(sol.time)
        self._duals = sol.duals
        if sol.status == "solved":
            st.xs, st.us = sol.xs, sol.us
            st.vnorm = model_value(self.problem, sub, sol)[1]
            st.message = "one real-time iteration (RTI)"
        else:
            st.status, st.vnorm = self._status(sol.status), float("nan")
            st.message = f"RTI subproblem {sol.status}"
        st.costs.append(self.problem.cost(st.xs, st.us, st.x_goal, st.weights))
        return self._result(st, t_start)

    # ----------------------------------------------------------------- the SCvx steps
    def _start(
        self, x0: ArrayLike, x_goal: ArrayLike, initial: tuple[ArrayLike, ArrayLike] | None,
        max_iterations: int | None, trust_radius: float | None, arrival_step: int | None, fresh: bool,
    ) -> PlanState:  # fmt: skip
        """The validated arguments as a fresh :class:`PlanState` (``ValueError`` before any change)."""
        c, p = self.config, self.problem
        weights = p.stage_weights(arrival_step)
        x0, x_goal = _check_range(_check_state("x0", x0), p), _check_state("x_goal", x_goal)
        cap = c.max_iterations if max_iterations is None else int(max_iterations)
        if cap < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations!r}")
        radius = c.trust_radius if trust_radius is None else float(trust_radius)
        if not (np.isfinite(radius) and cfg.TRUST_RADIUS_MIN <= radius <= cfg.TRUST_RADIUS_MAX):
            lo, hi = cfg.TRUST_RADIUS_MIN, cfg.TRUST_RADIUS_MAX
            raise ValueError(f"trust_radius must be in [{lo}, {hi}], got {trust_radius!r}")
        xs, us = self.initial_guess(x0, x_goal) if initial is None else _check_guess(initial, c.N)
        xs[0] = x0
        us = np.clip(us, -p.u_bound, p.u_bound)
        if self._aids and p.soft_limits and c.constraints and self._m_extra is None:
            self._m_extra = p.constraints(np.full((c.N + 1, 6), 0.1), np.zeros((c.N, 3)))[0].shape[1]
        limits = p.qp_limits(p.initial_backoff)
        st = PlanState(x0, x_goal, weights, xs, us, radius, cap, p.slack_weight, limits)
        st.duals = None if fresh else self._duals
        if self._m_extra is not None:
            st.g_backoff = np.zeros(self._m_extra)
        if c.trust_region == "adaptive" and fresh:
            st.merit = self._merit(st, xs, us)
        return st

    def _merit(self, st: PlanState, xs: FloatArray, us: FloatArray) -> float:
        return self.problem.merit(xs, us, st.x_goal, st.weights, st.slack_weight, st.limits, st.g_backoff)

    def _aids_on(self, st: PlanState) -> bool:
        """The two costly tail aids (correction QP, tube) act only from iteration cfg.TAIL_AIDS_AFTER + 1."""
        return self._aids and st.iteration > cfg.TAIL_AIDS_AFTER

    def _begin_iteration(self, st: PlanState, adaptive: bool) -> None:
        """Count the iteration; the back-offs follow the last rollout (tube, constraint copies), and the
        merit at the iterate with them."""
        st.iteration += 1
        st.radii.append(st.radius)
        if adaptive and st.iteration > 1 and self._update_backoffs(st):
            st.merit = self._merit(st, st.xs, st.us)

    def _update_backoffs(self, st: PlanState) -> bool:
        """Tail aids: the extra constraints' copies back off by the last rollout's change of g; the QP's
        state limits by twice its tracking error (a tube, as in tube MPC). True if one moved."""
        p, changed = self.problem, False
        if st.g_backoff is not None and st.g_backoff_next is not None:
            if not np.array_equal(st.g_backoff, st.g_backoff_next):
                st.g_backoff, changed = st.g_backoff_next, True
        if self._aids_on(st) and p.soft_limits:
            b = np.clip(2.0 * st.gap, cfg.ROLLOUT_MARGIN * p.half, cfg.TUBE_BACKOFF_MAX * p.half)
            limits = p.qp_limits(b)
            if not all(np.array_equal(u, v) for u, v in zip(limits, st.limits, strict=True)):
                st.limits, changed = limits, True
        return changed

    def _solve_step(self, st: PlanState, sub: Subproblem) -> _Step | None:
        """SCvx step 2: solve the subproblem; with the tail aids re-solve it with the affine term corrected
        by its solution's nonlinear defect (SQP's second-order correction, Nocedal & Wright 18.3); roll
        the solution out in closed loop (single shooting). None (status set) if the solve failed."""
        p, c = self.problem, self.config
        sol = self.solve_subproblem(sub)
        st.qp_times.append(sol.time)
        st.duals = sol.duals
        if sol.status != "solved":
            st.status = self._status(sol.status)
            st.message = f"subproblem {st.iteration} {sol.status} (trust radius {st.radius:g})"
            return None
        lin, vnorm = model_value(p, sub, sol)
        step_tr = self._trust_step(st.xs, st.us, sol.xs, sol.us)
        xq, uq = sol.xs, sol.us
        if self._aids_on(st):
            corrected = replace(sub, c=sub.c - p.dynamics_defect(xq, uq))
            sol2 = self.solve_subproblem(corrected)
            st.qp_times.append(sol2.time)
            st.duals = sol2.duals
            if sol2.status == "solved":
                xq, uq, vnorm = sol2.xs, sol2.us, model_value(p, corrected, sol2)[1]
        xr, ur, gains, st.gap = xq, uq, None, 0.0
        if c.feedback_rollout:
            xr, ur, gains = rollouts.feedback_rollout(p, xq, uq, st.x0, (sub.a, sub.b))
            st.gap = float(np.max(np.abs(xr - xq)))
        self._measure_constraint_gap(st, xq, uq, xr, ur)
        step = max(float(np.max(np.abs(xr - st.xs))), float(np.max(np.abs(ur - st.us))))
        return _Step(xq, uq, xr, ur, lin, vnorm, step_tr, step, p.cost(xr, ur, st.x_goal, st.weights), gains)

    def _measure_constraint_gap(
        self, st: PlanState, xq: FloatArray, uq: FloatArray, xr: FloatArray, ur: FloatArray
    ) -> None:
        """The next back-off of each extra constraint's copy: twice the largest change of g between the
        solution and its rollout, capped at cfg.CONSTRAINT_BACKOFF_MAX."""
        if st.g_backoff is None or not np.all(np.isfinite(xr)):
            return
        g_q = self.problem.constraints(xq, uq)[0]  # xq first: the constraint's memo then holds the rollout's
        err = np.max(np.abs(self.problem.constraints(xr, ur)[0] - g_q), axis=0)
        st.g_backoff_next = np.minimum(2.0 * err, cfg.CONSTRAINT_BACKOFF_MAX)

    def _trust_step(self, xs: FloatArray, us: FloatArray, xn: FloatArray, un: FloatArray) -> float:
        """Infinity norm of a step in trust-region units (inputs divided by their scale)."""
        du = np.abs(un - us) / self.problem.input_scale(xs)
        return max(float(np.max(np.abs(xn[1:] - xs[1:]))), float(np.max(du)))

    def _ratio_test(self, st: PlanState, step: _Step) -> bool:
        """SCvx steps 3-5: the ratio of actual to predicted merit decrease, the radius update, and the
        verdict (True: accept). A rejected step is first backtracked along (a tail aid)."""
        step.merit = self._merit(st, step.xs, step.us)
        step.predicted = st.merit - step.lin
        step.ratio = self._ratio(st.merit, step.lin, step.merit)
        st.trace.append({"it": st.iteration, "radius": st.radius, "ratio": step.ratio, "j": step.cost,
                         "j_pen": step.merit, "predicted": step.predicted, "actual": st.merit - step.merit,
                         "v": step.vnorm, "step": step.step, "gap": st.gap})  # fmt: skip
        st.radius = self._next_radius(st, step.ratio, step.step_tr)
        if step.ratio < cfg.RHO0 and self._aids:
            self._backtrack(st, step)
        return step.ratio >= cfg.RHO0

    def _ratio(self, merit: float, lin: float, merit_new: float) -> float:
        """rho = (J~(old) - J~(new)) / (J~(old) - L(new)); -inf rejects. A model predicting no decrease
        is stationary: accept unless the merit got worse (without soft limits a first iterate beyond the
        QP's hard bounds makes the model inconsistent, predicted < 0; such a step is taken)."""
        c = self.config
        predicted, actual = merit - lin, merit - merit_new
        tiny = c.cost_tol * max(1.0, abs(merit)) * 1e-3
        if predicted <= tiny:
            ratio = 1.0 if actual >= -tiny or not self.problem.soft_limits else -np.inf
        else:
            ratio = actual / predicted
        return ratio if np.isfinite(ratio) else -np.inf

    def _next_radius(self, st: PlanState, ratio: float, step_tr: float) -> float:
        """SCvx step 5, the radius update; a rejected step's radius is shrunk below the step it took (a
        radius the step did not reach would return the same step), with the tail aids by the quadratic
        interpolation a* = 1 / (2 (1 - rho)) of the merit along it (Conn, Gould & Toint 17.1)."""
        radius = st.radius
        if ratio < cfg.RHO0:
            f = cfg.TRUST_SHRINK
            if self._aids:
                a = 0.5 / (1.0 - ratio) if np.isfinite(ratio) else 0.0
                f = min(max(a, min(cfg.SHRINK_MIN, cfg.TRUST_SHRINK)), cfg.TRUST_SHRINK)
            return max(min(radius, step_tr) * f, cfg.TRUST_RADIUS_MIN * 0.999)
        if self._second_order and step_tr < (1.0 - 1e-3) * radius:
            self._fit_curvature(st, ratio)
        if ratio < cfg.RHO1:
            return max(radius * cfg.TRUST_SHRINK, cfg.TRUST_RADIUS_MIN)
        if ratio >= cfg.RHO2:
            return min(radius * cfg.TRUST_GROW, cfg.TRUST_RADIUS_MAX)
        return radius

    def _fit_curvature(self, st: PlanState, ratio: float) -> None:
        """The model's own curvature (not the trust region) limited an accepted step: over-curved (ratio
        above cfg.CURVATURE_HIGH; the PSD projection drops negative curvature) halves the second-order term,
        then (a tail aid) the whole model down to cfg.MODEL_SCALE_MIN; below rho2 they double back."""
        if ratio > cfg.CURVATURE_HIGH:
            if self._aids and st.hess_scale < cfg.MODEL_SCALE_MIN:
                st.model_scale = max(0.5 * st.model_scale, cfg.MODEL_SCALE_MIN)
            else:
                st.hess_scale *= 0.5
        elif ratio < cfg.RHO2:
            if st.model_scale < 1.0:
                st.model_scale = min(1.0, 2.0 * st.model_scale)
            else:
                st.hess_scale = min(1.0, 2.0 * st.hess_scale)

    def _backtrack(self, st: PlanState, step: _Step) -> None:
        """Tail aid: along a rejected step try alpha = 1/2, ... (closed-loop rollouts with the step's
        gains, no QP) and take the first whose merit decrease is >= rho1 alpha times the predicted one
        (Nocedal & Yuan 1998); ``step`` becomes it and the radius that shorter step."""
        p = self.problem
        if step.gains is None:
            return
        dx, du = step.xq - st.xs, step.uq - st.us
        alpha = 1.0
        for _ in range(cfg.BACKTRACK_HALVINGS):
            alpha *= 0.5
            xt = st.xs + alpha * dx
            ut = np.clip(st.us + alpha * du, -p.u_bound, p.u_bound)
            with np.errstate(all="ignore"):
                xe, ue = rollouts.closed_loop(p, xt, ut, step.gains, st.x0)
            me = self._merit(st, xe, ue)
            ratio = (st.merit - me) / (alpha * step.predicted) if step.predicted > 0 else -np.inf
            if np.isfinite(ratio) and ratio >= cfg.RHO1:
                step.xs, step.us, step.merit, step.ratio = xe, ue, me, float(ratio)
                st.gap = float(np.max(np.abs(xe - xt)))
                st.radius = max(alpha * step.step_tr, cfg.TRUST_RADIUS_MIN)
                step.cost = p.cost(xe, ue, st.x_goal, st.weights)
                step.step = max(float(np.max(np.abs(xe - st.xs))), float(np.max(np.abs(ue - st.us))))
                st.trace[-1].update(
                    j=step.cost, j_pen=me, actual=st.merit - me, alpha=alpha, ratio=step.ratio
                )
                return

    def _accept(self, st: PlanState, step: _Step, adaptive: bool) -> None:
        """SCvx step 4: the candidate becomes the iterate."""
        if adaptive:
            st.merit = step.merit
        st.xs, st.us, st.vnorm, st.gains = step.xs, step.us, step.vnorm, step.gains
        st.costs.append(step.cost)

    def _converged(self, st: PlanState, step: _Step, adaptive: bool) -> bool:
        """SCvx step 6, the stopping test: a clean iterate (virtual control and, adaptive, the true limits'
        violation below tolerance) that settled: J changed < cost_tol, or moved < cfg.STEP_TOL, or (adaptive)
        is stationary, or (an exact linear problem) the trust region was inactive. A stationary iterate
        still beyond a true limit raises the slack weight x10 instead (as exact-penalty SQP does)."""
        c, p = self.config, self.problem
        tol = c.virtual_control_tol * c.N
        violation = p.violation(st.xs, st.us, st.limits) if adaptive else 0.0
        clean = st.vnorm <= tol and violation <= tol
        moved_little = step.step < cfg.STEP_TOL
        settled = bool(np.isfinite(st.j_prev) and abs(step.cost - st.j_prev) < c.cost_tol)
        r_used = st.radii[-1]
        if adaptive:
            stationary = step.predicted <= c.cost_tol + c.stationarity_tol * abs(st.merit)
            stationary = stationary and step.step_tr < (1.0 - 1e-3) * r_used
            settled = bool((settled and step.predicted < c.cost_tol) or stationary)
            beyond = p.soft_limits and violation > tol and st.slack_weight < cfg.PENALTY_RAISE_MAX
            if (settled or moved_little) and not clean and beyond:
                st.slack_weight *= 10.0
                st.merit = self._merit(st, st.xs, st.us)
        st.j_prev = step.cost
        plain = clean and (settled or moved_little)
        exact = clean and not plain and self._exact and step.step < r_used * (1.0 - 1e-6)
        if plain or exact:
            st.status = "converged"
            st.message = f"converged in {st.iteration} iterations" + (
                " (trust region inactive, exact)" * exact
            )
        return st.status == "converged"

    def _check_rollout(self, st: PlanState) -> None:
        """A converged plan as one consistent trajectory: in multiple shooting (torque models) its
        closed-loop rollout replaces it; it fails if that rollout left it by more than cfg.FEEDBACK_TOL."""
        c = self.config
        final = c.torque and not c.feedback_rollout
        if final:
            xr, ur, st.gains = rollouts.feedback_rollout(self.problem, st.xs, st.us, st.x0)
            st.gap = float(np.max(np.abs(xr - st.xs))) if np.all(np.isfinite(xr)) else float("inf")
            st.xs, st.us = xr, ur
            st.costs.append(self.problem.cost(xr, ur, st.x_goal, st.weights))
        if (c.feedback_rollout or final) and not st.gap <= cfg.FEEDBACK_TOL:
            st.status = "failed"
            st.message = (
                f"closed-loop rollout left the converged iterate by {st.gap:.3g} > {cfg.FEEDBACK_TOL:g}"
            )

    def _check_goal(self, st: PlanState) -> None:
        """A settled plan is ``converged`` only if it is within every limit and ends at the goal: else
        ``infeasible`` (beyond a limit) or ``goal_not_reached`` (short of it), the message saying how far
        and which limit binds."""
        c = self.config
        a = self._assess(st)
        values, beyond, riding, err, speed = a.values, a.beyond, a.riding, a.error, a.speed
        if beyond:
            st.status = "infeasible"
            worst = ", ".join(f"{n} by {values[n]:.3g}" for n in beyond)
            st.message = f"settled beyond a limit ({worst}); ends {err:.3g} m from the goal"
        elif err > c.goal_tolerance[0] or speed > c.goal_tolerance[1]:
            st.status = "goal_not_reached"
            held = ", ".join(riding) if riding else "the horizon (no limit active)"
            outside = self._goal_outside(st.x_goal)
            tol_err, tol_speed = c.goal_tolerance
            st.message = (
                f"settled {err:.3g} m from the goal (tolerance {tol_err:g} m), end-effector speed "
                f"{speed:.3g} m/s (tolerance {tol_speed:g}); held by {held}" + outside
            )

    def _goal_outside(self, x_goal: FloatArray) -> str:
        p = self.config.params
        lo, hi = np.asarray(p.q_min), np.asarray(p.q_max)
        bad = [f"q[{j}] = {x_goal[j]:.4g} outside [{lo[j]:.4g}, {hi[j]:.4g}]"
               for j in range(3) if not lo[j] <= x_goal[j] <= hi[j]]  # fmt: skip
        return f"; the goal is outside the joint range: {', '.join(bad)}" if bad else ""

    def _assess(self, st: PlanState) -> _Assessment:
        """The iterate's :class:`_Assessment`, cached in ``st`` (the iterate no longer changes)."""
        if st.assessed is None:
            values = self.constraint_values(st.xs, st.us)
            beyond, riding = self._binding(st.xs, st.us, values)
            st.assessed = _Assessment(values, beyond, riding, *_end_error(st.xs, st.x_goal))
        return st.assessed

    def _binding(
        self, xs: FloatArray, us: FloatArray, values: dict[str, float]
    ) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """The limits a plan exceeds (beyond 1e-6 of the limit's scale; extra constraints beyond 1e-6 in
        their units) and those it rides (within 0.1 %: inputs and speeds on any stage, joint ranges at
        the final state; extra constraints within 1e-3)."""
        c, p = self.config, self.problem
        par = c.params
        lo, hi = np.asarray(par.q_min), np.asarray(par.q_max)
        half = 0.5 * (hi - lo)
        excess = {"u_max": float(np.max((np.abs(us) - p.u_max) / p.u_max)),
                  "q_range": float(np.max(np.maximum(xs[:, :3] - hi, lo - xs[:, :3]) / half))}  # fmt: skip
        ride = {"u_max": excess["u_max"],
                "q_range": float(np.max(np.maximum(xs[-1, :3] - hi, lo - xs[-1, :3]) / half))}  # fmt: skip
        if c.speed_limits:
            qd = np.asarray(par.qd_max)
            excess["qd_max"] = ride["qd_max"] = float(np.max((np.abs(xs[1:, 3:]) - qd) / qd))
        beyond = [n for n, v in excess.items() if v > 1e-6]
        riding = [n for n, v in ride.items() if v >= -1e-3]
        for con in c.constraints:
            v = values.get(con.name, float("-inf"))
            if v > 1e-6:
                beyond.append(con.name)
            elif v >= -1e-3:
                riding.append(con.name)
        return tuple(beyond), tuple(riding)

    def _result(self, st: PlanState, t_start: float) -> ScpResult:
        if not st.message:
            st.message = f"stopped after {st.cap} iterations"
        defect = float(np.max(np.abs(self.dynamics_defect(st.xs, st.us))))
        a = self._assess(st)
        return ScpResult(
            status=st.status, states=st.xs, inputs=st.us, costs=st.costs, iterations=st.iteration,
            solve_time=time.perf_counter() - t_start, constraint_max=a.values,
            virtual_control_norm=st.vnorm, dynamics_defect=defect, trust_radii=st.radii,
            next_trust_radius=st.radius, qp_times=st.qp_times, message=st.message, final_error=a.error,
            final_speed=a.speed, binding=a.beyond or a.riding, gains=st.gains,
        )  # fmt: skip

    @staticmethod
    def _status(solver_status: str) -> str:
        return "infeasible" if solver_status == "infeasible" else "failed"


def _check_state(name: str, x: ArrayLike) -> FloatArray:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (6,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite state (6,) [q (rad, rad, m), qd], got {x!r}")
    return arr


def project_state(x: FloatArray, params: Any) -> tuple[FloatArray, bool]:
    """x (6,) with q clamped into the joint range of ``params`` (BoomParams) and a velocity into a stop
    dropped, and whether it moved: what a policy plans from when a (noisy) measurement reads a joint
    beyond its stop, where it cannot be."""
    lo, hi = np.asarray(params.q_min), np.asarray(params.q_max)
    q, qd = x[:3], x[3:]
    if np.all((q > lo) & (q < hi)):
        return x, False
    qc = np.clip(q, lo, hi)
    into = ((qc <= lo) & (qd < 0)) | ((qc >= hi) & (qd > 0))
    out = np.concatenate((qc, np.where(into, 0.0, qd)))
    return out, bool(np.any(out != x))


def _check_range(x0: FloatArray, problem: Problem) -> FloatArray:
    """x0 with its joint positions clamped into the range; ``ValueError`` if one is beyond it by more than
    1e-6 of the half-range (a joint cannot be beyond its stop: a measurement that is must be projected)."""
    lo, hi = problem.x_true[0][:3], problem.x_true[1][:3]
    tol = 1e-6 * problem.half[:3]
    bad = (x0[:3] < lo - tol) | (x0[:3] > hi + tol)
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"x0 joint {j} position {x0[j]:.6g} is outside the joint range [{lo[j]:.6g}, {hi[j]:.6g}] "
            "(rad, rad, m); project it into the range first (MPCPolicy does)"
        )
    out = x0.copy()
    out[:3] = np.clip(x0[:3], lo, hi)
    return out


def _end_error(xs: FloatArray, x_goal: FloatArray) -> tuple[float, float]:
    """End-effector distance (m) of the final state of xs (N+1, 6) from x_goal (6,), and its speed (m/s)."""
    x_end = xs[-1]
    if not np.all(np.isfinite(x_end)):
        return float("inf"), float("inf")
    err = float(np.linalg.norm(forward_kinematics(x_end[:3]) - forward_kinematics(x_goal[:3])))
    return err, float(np.linalg.norm(jacobian(x_end[:3]) @ x_end[3:]))


def _check_guess(initial: tuple[ArrayLike, ArrayLike], n: int) -> tuple[FloatArray, FloatArray]:
    xs, us = (np.array(v, dtype=float) for v in initial)
    if xs.shape != (n + 1, 6) or us.shape != (n, 3):
        raise ValueError(
            f"initial guess must be states ({n + 1}, 6) and inputs ({n}, 3), got {xs.shape}, {us.shape}"
        )
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(us))):
        raise ValueError("initial guess must be finite (got NaN or inf)")
    return xs, us
