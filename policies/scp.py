"""Sequential convex programming (paper §4) for every dynamics model, with the SCvx safeguards.

Problem (the paper's J, x_0 fixed)::

    minimize   (x_N - x_g)^T P (x_N - x_g) + sum_{k<N} (x_k - x_g)^T Q (x_k - x_g) + u_k^T R u_k
    subject to x_{k+1} = f_d(x_k, u_k),  |u_k| <= u_max,  q_min <= q_k <= q_max,
               (optional) |qd_k| <= qd_max,  (optional) g_j(x_k, u_k) <= 0  (``StageConstraint``)

Each iteration linearizes f_d (exact RK4 Jacobians) and the extra constraints about the previous
iterate and solves a convex QP inside an infinity-norm trust region, folded into the variable bounds
together with the joint ranges, speed and actuator limits. Two trust-region modes:

``fixed``
    the paper's: radius 1 on every state and input entry, every step accepted, stop when the cost
    changes by less than ``cost_tol`` or the iterate stops moving (``step_tol``). The default for the
    ``accel`` reproduction (where f_d is linear, so the SCP converges to the one convex QP's optimum).
``adaptive``
    SCvx (Mao, Szmuk, Acikmese 2016): the penalized nonlinear cost
    J~ = J + lambda (sum |x_{k+1} - f_d(x_k, u_k)|_1 + sum max(0, g)) is compared with its convex model
    L = J + lambda (|v|_1 + |s|_1); rho = (J~(old) - J~(new)) / (J~(old) - L(new)) accepts the step
    if rho >= rho0 and shrinks/grows the radius below rho1 / above rho2. The default for torque models.

Virtual control v_k (an L1-penalized additive input on every dynamics row) keeps every subproblem
feasible; it is on by default for torque models. A plan only counts as ``converged`` when its virtual
control is below ``virtual_control_tol`` and its linearized constraints hold; otherwise the status
says what happened (``max_iterations``, ``infeasible``, ``failed``).

Torque models (defaults, each measured on the seeded suite of ``studies.benchmarks.torque``):
every iterate is a TV-LQR closed-loop rollout of the subproblem's solution (``feedback_rollout``), so
the SCvx merit is the true cost plus the violations of the true limits, and the convex model is made
to agree with it at the iterate: the state limits are soft rows with the merit's own weights
(``soft_state_bounds``), backed off by the rollouts' tracking error (``rollout_margin``); the QP adds
the PSD part of the dynamics' Lagrangian curvature from the previous QP's duals (``second_order``);
the loop stops at SCvx stationarity (``stationarity_tol``: the model, its trust region inactive,
predicts almost no decrease) and the accepted iterate lies within every true limit. The per-iteration
record of the adaptive loop (radius, ratio, J, predicted and actual decrease, rollout gap) is kept
in ``SCPPlanner.last_trace`` for diagnosis.

Tail aids (``ScpConfig.tail_aids``, on by default for the torque models; each also a field of its
own): a second-order correction QP per iteration and a tube back-off of the state limits by the
rollouts' tracking error (both from iteration 6 on, ``tail_aids_after``), backtracking along a rejected
step, a rejected step's radius from the quadratic interpolation of the merit along it, scaling of an
over-curved model and back-off rows for the extra constraints. On the seeded earth suite they take
the share converged within 30 iterations from 86 % to 99 %, and the paper task (4 iterations) does
not pay for them (see ``ScpConfig`` and docs/results/torque.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from policies.qp import QP_SOLVERS, SparseScpQP, _Pattern
from reachboom_gym.config import EnvConfig
from reachboom_gym.model import (
    BoomParams,
    check_model,
    closed_loop_rollout,
    coriolis,
    gravity_torque,
    linearize,
    mass_diagonal,
    rollout,
)
from reachboom_gym.model.discretize import accel_matrices, discrete_step
from reachboom_gym.model.dynamics import TORQUE_MODELS

FloatArray = NDArray[np.float64]

#: The authors' weights (paper §4.2, authors' code): P = 1e3 I, Q = 2 diag(...), R = diag(...).
PAPER_P: tuple[float, ...] = (1e3,) * 6
PAPER_Q: tuple[float, ...] = (0.02, 0.02, 0.002, 0.002, 0.002, 0.0002)
PAPER_R: tuple[float, ...] = (0.1, 0.1, 0.001)

#: Fast-path and reference solvers accepted by ``ScpConfig.solver``.
SCP_SOLVERS: tuple[str, ...] = (*QP_SOLVERS, "cvxpy", "cvxpy_rebuild")
TRUST_REGIONS: tuple[str, ...] = ("fixed", "adaptive")
INITIAL_GUESSES: tuple[str, ...] = ("rollout", "straight", "inverse_dynamics")
#: Statuses of a plan.
STATUSES: tuple[str, ...] = ("converged", "max_iterations", "infeasible", "failed")


@runtime_checkable
class StageConstraint(Protocol):
    """An extra nonlinear inequality g(x_k, u_k) <= 0 on every stage k = 0..N, linearized like f_d."""

    name: str

    def evaluate(self, xs: FloatArray, us: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """xs (N+1, 6), us (N+1, 3) (last input repeated) -> g (N+1, m), dg/dx (N+1, m, 6),
        dg/du (N+1, m, 3); g <= 0 is safe."""
        ...


def _diag6(name: str, v: Any, n: int) -> tuple[float, ...]:
    arr = np.asarray(v, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be {n} finite numbers >= 0 (a diagonal), got {v!r}")
    return tuple(float(a) for a in arr)


@dataclass(frozen=True)
class ScpConfig:
    """Settings of :class:`SCPPlanner` (frozen; ``None`` fields take the model's default, see below).

    Attributes:
        dynamics: dynamics model name (``accel``, ``paper``, ``lagrangian``).
        params: boom parameters (joint ranges, speed limits, gravity, masses).
        u_max: actuator limits (3,) in the input's units (rad/s^2, rad/s^2, m/s^2 or N*m, N*m, N).
        P, Q, R: diagonals of the terminal (6,), stage-state (6,) and input (3,) weights.
        N: horizon (number of inputs).
        dt: control period, s.
        substeps: RK4 substeps per period.
        trust_radius: infinity-norm trust-region radius (state and input entries, SI units).
        trust_region: ``fixed`` (paper) or ``adaptive`` (SCvx); None -> fixed for accel, else adaptive.
        trust_radius_min, trust_radius_max: adaptive radius bounds.
        rho0, rho1, rho2: SCvx accept / shrink / grow thresholds.
        trust_grow, trust_shrink: radius factors on a good (ratio >= rho2) / poor (< rho1) step. A rejected
            step shrinks the radius to ``trust_shrink`` times the step it took (in trust-region units), not
            the radius: a radius the step did not reach would return the same step again (measured: five
            identical rejected iterations in a row on earth).
        cost_tol: stop when |J_i - J_{i-1}| < cost_tol (absolute, the paper's 1e-6); in ``adaptive`` mode
            only if the model's predicted decrease is below it as well (a small cost change at a small
            trust radius is not convergence).
        stationarity_tol: ``adaptive`` mode also stops when the convex model, its trust region inactive
            (the step shorter than the radius), predicts a decrease below cost_tol + stationarity_tol * J:
            the standard SCvx stationarity test, relative so it means the same for J = 0.2 and J = 8.
        step_tol: ... or when the iterate moves less than this (infinity norm).
        max_iterations: SCP iteration cap.
        speed_limits: bound |qd| <= params.qd_max; None -> off for accel, on for torque models.
        virtual_control: L1-penalized virtual control; None -> off for accel, on for torque models.
        virtual_control_weight: its penalty lambda; None -> 1e3 with ``feedback_rollout`` (every iterate
            is then dynamically feasible, so v only lets the model buy decreases the rollout cannot
            deliver: at 10 the QP moved d3 by v at 10 per metre and the ratio test rejected every step,
            measured trust-region collapse on earth), else 10 (multiple shooting, e.g. the MPC; 1e3
            stalled the SCvx radius at 1e-2 there).
        slack_weight: L1 penalty of the slacks of the extra constraints and of the true state limits
            (``soft_state_bounds``), in the QP and the merit alike; None -> 10 with ``feedback_rollout``,
            else (still None when resolved) ``virtual_control_weight``: one shared weight, as before.
        virtual_control_tol: a converged plan has sum |v|_1 + |s|_1 <= virtual_control_tol * N.
        initial_guess: ``rollout`` (zero accel / gravity-compensating torque held from x0: dynamically
            feasible, so the first trust region always contains a feasible point) or ``straight``
            (joint straight line, zero input: not dynamically feasible, so with the paper's hard trust
            region the first subproblem can be infeasible, e.g. a 2 rad swing in 4 s); None -> rollout.
        solver: ``piqp`` (default, measured fastest at the exact optimum), ``osqp``, ``cvxpy`` (the
            readable reference, compiled once with Parameters) or ``cvxpy_rebuild`` (the paper's way:
            a new cvxpy problem every iteration; the benchmark baseline).
        solver_eps: QP solver tolerance; None -> 1e-9 (PIQP, cvxpy) or 1e-6 (OSQP, with polishing: at
            1e-7 and below it hits its iteration cap on these problems).
        constraints: extra :class:`StageConstraint` s, linearized each iteration.
        feedback_rollout: make every iterate a closed-loop nonlinear rollout of the subproblem's solution
            x*, u*: u_k = u*_k + K_k (x_k - x*_k) with time-varying LQR gains K_k (same P, Q, R) from
            the subproblem's linearization. Every iterate is then dynamically feasible (the SCvx ratio
            compares true costs; no defect penalty is needed) and re-simulating the returned inputs
            reproduces the returned states exactly. Needed for the
            torque models: the gravity-loaded boom is open-loop unstable (an inverted pendulum when it
            points up), and over the paper task's 10 s the RK4 map amplifies a 1e-10 defect by ~1e10
            (mars) to ~1e14 (earth). None -> on for torque models, off for accel.
        feedback_tol: a plan whose last closed-loop rollout left the subproblem's solution by more than this
            (infinity norm over states, SI units) is not ``converged`` (status ``failed``).
        feedback_q: stage-state weights (6,) of the TV-LQR gains of the feedback rollouts (terminal P and
            input R as in the cost); None -> 1 on every state for torque models with ``feedback_rollout``,
            else Q. The cost's Q (0.0002 on the boom speed) barely corrects mid-trajectory deviations, so
            a rollout drifted ~1e-3 off the QP's plan and over the speed limits the plan rides; tighter
            tracking made the SCvx model and the merit agree (measured on 30 earth pairs: 87 % vs 77 %
            converged with Q).
        soft_state_bounds: joint ranges and speed limits as L1-penalized rows (two per component and
            stage: at the true limit with ``slack_weight``, at the ``rollout_margin`` back-off with
            ``margin_weight``), charged the same in the merit, instead of hard QP bounds; the far side of
            each range stays a hard bound. None -> on with ``feedback_rollout`` and virtual control. A
            rollout iterate can sit a hair beyond a limit; as a hard bound the QP had to jump back with
            virtual control while the merit charged the violation, and the ratio test rejected every
            step however small (see :meth:`SCPPlanner._soft_bound_rows`). Cost: 12 more rows and slacks
            per stage; PIQP's solve on the paper task 6.5 -> 13.6 ms (rows stored sparse).
        rollout_margin: with ``soft_state_bounds``, the QP's state limits sit this fraction of each
            half-range inside the true ones, so a rollout's tracking error stays inside the true limits
            (measured on 30 earth pairs: 87 % converged at 1e-3, 70 % at 1e-4). The plan is then the
            optimum of the slightly tighter problem: +0.14 % in cost on the paper task, whose boom rides
            its speed limit.
        polish, rollout_margin_min: with ``polish``, a plan converged on backed-off limits goes on with
            the back-off cut to twice the latest rollout's tracking error (at least rollout_margin_min of
            each half-range) until it is no longer loose: the paper task then ends within 0.035 % of the
            true-limit optimum (6 iterations instead of 4). Off by default: the extra iterations pushed
            suite cases past the 30-iteration cap (measured on 30 earth pairs: 77 % vs 87 %).
        margin_weight: penalty of the back-off rows (small: the band is no violation, but the QP should
            plan inside it).
        second_order: add the PSD part of the Lagrangian curvature of the dynamics (stage blocks of
            sum_i lambda_i d2 f_d,i / dz^2 from the previous QP's duals, see
            :meth:`SCPPlanner._lagrangian_hessian`) to the QP, and to the model the ratio test uses.
            None -> on with ``feedback_rollout``; PIQP only. First-order SCP's slow tail on the loaded
            boom (ratio ~0.4 at radius ~1e-2, J -0.5 %/iteration) is this missing curvature (measured on
            30 earth pairs: 87 % vs 77 % converged within 30 iterations). Cost: ~8 ms per iteration on
            the paper task (the batched linearize of 9 N perturbed points and the eigendecompositions).
        curvature_high: when the model's own curvature (not the trust region) limited an accepted step
            and its ratio exceeded this, the model is over-curved (the PSD projection drops negative
            curvature): the second-order term's scale halves; it doubles back (up to 1) below rho2.
        tail_aids: the default of the six SCvx tail aids below (each ``None`` field takes it; they only
            act in ``adaptive`` mode with ``feedback_rollout`` and a fast-path solver). None: on for
            the torque models. Measured on the seeded 100-pair suite of
            :mod:`studies.benchmarks.torque` (<= 30 iterations, docs/results/torque.md has the
            current run): earth 86 % converged without them, 99 % with them (mars 99 -> 100 %, moon and
            zero 100 % either way).
        tail_aids_after: the second-order correction and the tube back-off (the two aids that cost an
            easy plan a QP per iteration or extra iterations) act only from iteration
            ``tail_aids_after + 1`` of a :meth:`SCPPlanner.plan` call on: a tail treatment for plans
            still running, not a toll on the ones that converge in a few iterations (the paper task:
            4 iterations, 4 QPs, ~72 ms; with the two from the first iteration 8 QPs or 6 iterations,
            104-114 ms). Measured on the earth suite (with the defaults otherwise): 4 -> 98 %,
            5 -> 99 %, 6 -> 98 %; 0 -> 96 % (early in a plan the tube's back-off follows the large
            tracking errors of the first big steps and over-tightens).
        second_order_correction: after each subproblem, re-solve it once with the dynamics rows' affine
            term corrected by the nonlinear defect of its solution, c_k + f_d(x*_k, u*_k) - x*_{k+1}
            (everything else as in the first solve), and roll out that solution: the second-order
            correction step of SQP (Nocedal & Wright, Numerical Optimization, section 18.3). The
            linearized trajectory then lies on the nonlinear one to second order, so the limits the QP
            rides are where the rollout meets them (without it a rollout drifted up to 10 % of the step
            off its plan and the ratio test saw a different trajectory; earth 86 -> 92 % alone). Costs a
            second QP per iteration (``ScpResult.qp_times`` lists both; ``iterations`` counts SCP
            iterations, i.e. linearizations).
        backtracking: on a rejected step, try up to this many halvings of the step along the same
            direction (closed-loop rollouts with the step's gains, no new QP) and accept the first whose
            merit decrease is >= rho1 times alpha times the predicted one (Nocedal & Yuan's combination of
            trust region and line search); the radius becomes that shorter step. None -> 1 with
            ``tail_aids``, else 0.
        model_scaling, model_scale_min: once the second-order term's scale is below ``model_scale_min``
            and steps that the model's own curvature limited still see ratio > ``curvature_high``, scale
            the whole model curvature (the cost's Gauss-Newton part too; its gradient stays exact) by
            halves down to ``model_scale_min``, doubling back below rho2 (Levenberg-Marquardt style, in
            the other direction: the convex model cannot hold the negative curvature the gravity-loaded
            path has, and the ratio sat at 1.7-2 with the radius at its maximum).
        tube_backoff, tube_backoff_max: the QP's state limits back off by twice the last rollout's
            tracking error (between ``rollout_margin`` and ``tube_backoff_max`` of each half-range; a
            constraint tightening by the expected tracking error, as in tube MPC) instead of the fixed
            ``rollout_margin``: rollouts of large steps left the speed and joint limits by more than the
            fixed back-off and were rejected for it every second iteration. The cap was 1e-2 first:
            the earth rejections that remained were rollouts crossing the theta1 speed limit by
            2-5 % of it (tracking errors 0.02-0.05 rad/s on a 1 rad/s limit, measured per merit term),
            so it is 0.05 (earth 97 -> 98 %; 0.03 gives the same).
        shrink_interpolation, shrink_min: a rejected step (ratio r < rho0) shrinks the radius to
            a* times the step taken, a* = 1 / (2 (1 - r)), the minimizer of the quadratic in the step
            fraction that matches the merit at both ends and the model's predicted slope at the start
            (the interpolation rule of trust-region methods: Conn, Gould & Toint, *Trust-Region Methods*,
            section 17.1; Dennis & Schnabel section 6.4), clipped to [shrink_min, trust_shrink] (a
            shrink_min above trust_shrink leaves trust_shrink: plain shrinking). A step
            the merit says overshot badly (r = -1: a* = 0.25) then costs one rejection instead of
            halving the radius three times over consecutive iterations (measured on a stalled earth case:
            the bending moment's curvature made every step above ~1e-3 worse while the radius halved
            0.09 -> 0.011 over the last four iterations). Earth suite: 98 % with shrink_min 0.1, 99 %
            with 0.25 (the default).
        constraint_backoff, constraint_backoff_max: the extra constraints (the bending moment) get a
            second row each, backed off by twice the last rollout's change of g (at most
            ``constraint_backoff_max``, the constraint's units) and charged at ``margin_weight`` in the QP
            and merit alike (as the state limits' back-off rows): a plan riding the moment limit no longer
            sees its rollout cross it (ratio stuck near 0.4 at radius ~0.02). Not with the cvxpy solvers.
        stop_when_exact: for ``accel`` without extra constraints (an exactly linear problem), also stop
            as soon as the trust region is inactive at the subproblem's solution: that solution then
            satisfies the KKT conditions of the whole problem, so it is the optimum (interior-point
            solvers only; OSQP keeps the paper's rule).
        limit_margin: relative back-off of every bound (joint range, speeds, actuators) in the QP, so
            solver tolerance and float32 observations never put a plan a hair beyond a limit.
    """

    dynamics: str = "accel"
    params: BoomParams = field(default_factory=BoomParams)
    u_max: tuple[float, float, float] = (0.075, 0.075, 0.5)
    P: tuple[float, ...] = PAPER_P
    Q: tuple[float, ...] = PAPER_Q
    R: tuple[float, ...] = PAPER_R
    N: int = 100
    dt: float = 0.1
    substeps: int = 1
    trust_radius: float = 1.0
    trust_region: str | None = None
    trust_radius_min: float = 1e-4
    trust_radius_max: float = 10.0
    rho0: float = 0.0
    rho1: float = 0.25
    rho2: float = 0.7
    trust_grow: float = 2.0
    trust_shrink: float = 0.5
    cost_tol: float = 1e-6
    stationarity_tol: float = 1e-4
    step_tol: float = 1e-6
    max_iterations: int = 50
    speed_limits: bool | None = None
    virtual_control: bool | None = None
    virtual_control_weight: float | None = None
    slack_weight: float | None = None
    virtual_control_tol: float = 1e-6
    initial_guess: str | None = None
    solver: str = "piqp"
    solver_eps: float | None = None
    constraints: tuple[StageConstraint, ...] = ()
    feedback_rollout: bool | None = None
    final_rollout: bool | None = None
    input_trust_scaling: bool = True
    feedback_tol: float = 1e-2
    soft_state_bounds: bool | None = None
    rollout_margin: float = 1e-3
    rollout_margin_min: float = 2.5e-4
    polish: bool = False
    margin_weight: float = 0.1
    feedback_q: tuple[float, ...] | None = None
    second_order: bool | None = None
    curvature_high: float = 1.1
    tail_aids: bool | None = None
    tail_aids_after: int = 5
    second_order_correction: bool | None = None
    backtracking: int | None = None
    model_scaling: bool | None = None
    model_scale_min: float = 0.5
    tube_backoff: bool | None = None
    tube_backoff_max: float = 0.05
    constraint_backoff: bool | None = None
    shrink_interpolation: bool | None = None
    shrink_min: float = 0.25
    constraint_backoff_max: float = 0.05
    limit_margin: float = 1e-6
    stop_when_exact: bool = True

    def __post_init__(self) -> None:  # noqa: C901 - one check per field
        check_model(self.dynamics)
        object.__setattr__(self, "P", _diag6("P", self.P, 6))
        object.__setattr__(self, "Q", _diag6("Q", self.Q, 6))
        object.__setattr__(self, "R", _diag6("R", self.R, 3))
        um = np.asarray(self.u_max, dtype=float).reshape(-1)
        if um.shape != (3,) or not np.all(np.isfinite(um)) or np.any(um <= 0):
            raise ValueError(f"u_max must be 3 finite numbers > 0, got {self.u_max!r}")
        object.__setattr__(self, "u_max", tuple(float(a) for a in um))
        if int(self.N) != self.N or self.N < 1:
            raise ValueError(f"N must be an integer >= 1, got {self.N!r}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a finite period > 0 s, got {self.dt!r}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        for name in ("trust_radius", "trust_radius_min", "trust_radius_max"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not self.trust_radius_min <= self.trust_radius <= self.trust_radius_max:
            raise ValueError(
                f"trust_radius must lie in [trust_radius_min, trust_radius_max] = "
                f"[{self.trust_radius_min}, {self.trust_radius_max}], got {self.trust_radius}"
            )
        if not (0.0 <= self.rho0 < self.rho1 < self.rho2 < 1.0):
            raise ValueError(f"need 0 <= rho0 < rho1 < rho2 < 1, got {self.rho0}, {self.rho1}, {self.rho2}")
        if not (np.isfinite(self.trust_grow) and self.trust_grow > 1.0):
            raise ValueError(f"trust_grow must be finite and > 1, got {self.trust_grow!r}")
        if not (0.0 < self.trust_shrink < 1.0):
            raise ValueError(f"trust_shrink must be in (0, 1), got {self.trust_shrink!r}")
        if not (np.isfinite(self.curvature_high) and self.curvature_high > 1.0):
            raise ValueError(f"curvature_high must be finite and > 1, got {self.curvature_high!r}")
        for name in ("virtual_control_weight", "slack_weight", "margin_weight"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0 (or None), got {v!r}")
        for name in ("rollout_margin", "rollout_margin_min"):
            if not (0.0 <= getattr(self, name) < 0.1):
                raise ValueError(f"{name} must be in [0, 0.1), got {getattr(self, name)!r}")
        if not (0.0 < self.shrink_min < 1.0):
            raise ValueError(f"shrink_min must be in (0, 1), got {self.shrink_min!r}")
        ta = self.tail_aids_after
        if isinstance(ta, bool) or int(ta) != ta or ta < 0:
            raise ValueError(f"tail_aids_after must be an integer >= 0 (iterations), got {ta!r}")
        bt = self.backtracking
        if bt is not None and (int(bt) != bt or bt < 0):
            raise ValueError(f"backtracking must be an integer >= 0 (or None), got {bt!r}")
        if not (0.0 < self.model_scale_min <= 1.0):
            raise ValueError(f"model_scale_min must be in (0, 1], got {self.model_scale_min!r}")
        for name in ("tube_backoff_max", "constraint_backoff_max"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {getattr(self, name)!r}")
        if not (np.isfinite(self.stationarity_tol) and self.stationarity_tol >= 0):
            raise ValueError(f"stationarity_tol must be finite and >= 0, got {self.stationarity_tol!r}")
        if self.feedback_q is not None:
            object.__setattr__(self, "feedback_q", _diag6("feedback_q", self.feedback_q, 6))
        for name in ("cost_tol", "step_tol", "virtual_control_tol", "solver_eps", "feedback_tol"):
            v = getattr(self, name)
            if v is None and name == "solver_eps":
                continue
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not (0.0 <= self.limit_margin < 0.1):
            raise ValueError(f"limit_margin must be in [0, 0.1), got {self.limit_margin!r}")
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 1:
            raise ValueError(f"max_iterations must be an integer >= 1, got {self.max_iterations!r}")
        if self.trust_region is not None and self.trust_region not in TRUST_REGIONS:
            raise ValueError(
                f"trust_region must be one of {list(TRUST_REGIONS)} or None, got {self.trust_region!r}"
            )
        if self.initial_guess is not None and self.initial_guess not in INITIAL_GUESSES:
            raise ValueError(
                f"initial_guess must be one of {list(INITIAL_GUESSES)} or None, got {self.initial_guess!r}"
            )
        if self.solver not in SCP_SOLVERS:
            raise ValueError(f"unknown solver {self.solver!r}; accepted: {list(SCP_SOLVERS)}")
        cons = tuple(self.constraints)
        for c in cons:
            if not isinstance(c, StageConstraint):
                raise ValueError(f"constraints must follow the StageConstraint protocol, got {c!r}")
        object.__setattr__(self, "constraints", cons)

    @property
    def torque(self) -> bool:
        """Whether the inputs are torques/forces (a torque model)."""
        return self.dynamics in TORQUE_MODELS

    def resolved(self) -> ScpConfig:
        """A copy with every ``None`` default replaced by the model's value."""
        t = self.torque
        fb = t if self.feedback_rollout is None else self.feedback_rollout
        vc = t if self.virtual_control is None else self.virtual_control
        vcw = self.virtual_control_weight or (1e3 if fb else 10.0)
        tr = self.trust_region or ("adaptive" if t else "fixed")
        can = bool(fb and tr == "adaptive" and self.solver in QP_SOLVERS)  # where the tail aids act
        soft = bool((fb and vc) if self.soft_state_bounds is None else self.soft_state_bounds)

        aids = t if self.tail_aids is None else bool(self.tail_aids)

        def aid(v: bool | None) -> bool:
            return bool(aids if v is None else v) and can

        return replace(
            self,
            second_order_correction=aid(self.second_order_correction),
            backtracking=int(self.backtracking if self.backtracking is not None else aids) * can,
            model_scaling=aid(self.model_scaling),
            tube_backoff=aid(self.tube_backoff) and soft,
            constraint_backoff=aid(self.constraint_backoff) and soft and bool(self.constraints),
            shrink_interpolation=aid(self.shrink_interpolation),
            virtual_control_weight=vcw,
            slack_weight=self.slack_weight or (10.0 if fb else None),
            feedback_q=self.feedback_q
            if self.feedback_q is not None
            else ((1.0,) * 6 if fb and t else self.Q),
            trust_region=tr,
            speed_limits=t if self.speed_limits is None else self.speed_limits,
            virtual_control=t if self.virtual_control is None else self.virtual_control,
            initial_guess=self.initial_guess or ("inverse_dynamics" if t else "rollout"),
            feedback_rollout=t if self.feedback_rollout is None else self.feedback_rollout,
            final_rollout=t if self.final_rollout is None else self.final_rollout,
            second_order=bool(fb if self.second_order is None else self.second_order)
            and self.solver == "piqp",
            soft_state_bounds=soft,
            solver_eps=self.solver_eps or (1e-6 if self.solver == "osqp" else 1e-9),
        )

    @classmethod
    def from_env_config(cls, config: EnvConfig, **overrides: Any) -> ScpConfig:
        """Settings matching an env's configuration (model, params, limits, dt, Q, R), then overrides."""
        known = {f.name for f in fields(cls)}
        bad = sorted(set(overrides) - known)
        if bad:
            raise ValueError(f"unknown ScpConfig fields {bad}; accepted: {sorted(known)}")
        base: dict[str, Any] = {
            "dynamics": config.dynamics,
            "params": config.params,
            "u_max": tuple(config.u_max),
            "dt": config.dt,
            "substeps": config.substeps,
            "Q": tuple(config.Q),
            "R": tuple(config.R),
        }
        base.update(overrides)
        return cls(**base)


@dataclass(frozen=True)
class ScpResult:
    """The outcome of :meth:`SCPPlanner.plan`.

    Attributes:
        status: ``converged``, ``max_iterations``, ``infeasible`` (a subproblem had no solution) or
            ``failed`` (solver failure or trust region collapsed). Only ``converged`` is a usable plan.
        states: planned states (N+1, 6) (the last accepted iterate; the initial guess if none).
        inputs: planned inputs (N, 3).
        costs: the paper's J of each accepted iterate, one per iteration.
        iterations: SCP iterations (linearizations; one convex subproblem each, two with
            ``second_order_correction``: ``qp_times`` has one entry per QP solved).
        solve_time: wall time of the whole plan, s.
        constraint_max: name -> largest value of that constraint over the trajectory (<= 0 safe),
            evaluated on the nonlinear functions at the returned plan; includes ``u_max``,
            ``q_range`` and (if on) ``qd_max`` as excesses over the limit (max |u| - u_max, ...).
        virtual_control_norm: sum |v|_1 + |s|_1 of the last subproblem (0 without virtual control).
        dynamics_defect: max |x_{k+1} - f_d(x_k, u_k)| of the returned plan (infinity norm).
        trust_radii: the radius used in each iteration.
        next_trust_radius: the radius the (adaptive) update left for a following solve.
        qp_times: solver time of each subproblem, s.
        message: a human-readable note on why it stopped.
    """

    status: str
    states: FloatArray
    inputs: FloatArray
    costs: list[float]
    iterations: int
    solve_time: float
    constraint_max: dict[str, float]
    virtual_control_norm: float
    dynamics_defect: float
    trust_radii: list[float]
    next_trust_radius: float
    qp_times: list[float]
    message: str = ""

    @property
    def success(self) -> bool:
        """True if the plan converged."""
        return self.status == "converged"

    @property
    def cost(self) -> float:
        """Final cost J (NaN if there is none)."""
        return self.costs[-1] if self.costs else float("nan")


def trajectory_cost(
    xs: FloatArray, us: FloatArray, x_goal: FloatArray, p: FloatArray, q: FloatArray, r: FloatArray
) -> float:
    """The paper's J for states (N+1, 6), inputs (N, 3), goal (6,) and weight diagonals."""
    e = xs - x_goal
    return float(np.sum(p * e[-1] ** 2) + np.sum(q * e[:-1] ** 2) + np.sum(r * us**2))


class SCPPlanner:
    """SCP trajectory planner (see the module docstring); build once, call :meth:`plan` many times.

    Args:
        config: planner settings; ``None`` fields are resolved for the model (``config.resolved()``).
    """

    def __init__(self, config: ScpConfig | None = None, **overrides: Any) -> None:
        config = config or ScpConfig()
        if overrides:
            known = {f.name for f in fields(ScpConfig)}
            bad = sorted(set(overrides) - known)
            if bad:
                raise ValueError(f"unknown ScpConfig fields {bad}; accepted: {sorted(known)}")
            config = replace(config, **overrides)
        self.config = config.resolved()
        c = self.config
        self._p, self._q, self._r = (np.asarray(v) for v in (c.P, c.Q, c.R))
        self._umax = np.asarray(c.u_max)
        prm = c.params
        xmin = np.concatenate((prm.q_min, -np.asarray(prm.qd_max) if c.speed_limits else np.full(3, -np.inf)))
        xmax = np.concatenate((prm.q_max, np.asarray(prm.qd_max) if c.speed_limits else np.full(3, np.inf)))
        shrink = 1.0 - c.limit_margin
        # with rollouts the QP's state limits sit a little inside the true ones (``rollout_margin``)
        x_shrink = 1.0 - max(c.limit_margin, c.rollout_margin if c.soft_state_bounds else 0.0)
        finite = np.isfinite(xmin) & np.isfinite(xmax)
        lo_f, hi_f = np.where(finite, xmin, 0.0), np.where(finite, xmax, 0.0)
        mid, half = 0.5 * (lo_f + hi_f), 0.5 * (hi_f - lo_f)
        self._xmin = np.where(finite, mid - x_shrink * half, xmin)
        self._xmax = np.where(finite, mid + x_shrink * half, xmax)
        self._xlim = (xmin, xmax)  # the true state limits (the merit charges only their violation)
        self._half, self._finite = half, finite
        self._b_used = np.zeros(6)
        self._ubound = shrink * self._umax  # the QP's actuator bound
        self._wcur = self.stage_weights(None)  # state weights (N+1, 6) of the current plan call
        self._m_rows: int | None = None  # rows of the extra constraints, known after the first eval
        self._qp: SparseScpQP | None = None
        self._ref: Any = None  # cvxpy reference subproblem, built on first use
        self.last_qp_solution: FloatArray | None = None
        self.last_trace: list[dict[str, float]] = []
        self._hess_scale = 1.0  # adaptive scale of the second-order term within one plan call
        self._model_scale = 1.0  # adaptive scale of the whole model curvature (``model_scaling``)
        self._slack_weight = float(c.slack_weight or c.virtual_control_weight or 10.0)
        self._lam_s = self._slack_weight  # raised within a plan call if a limit stays violated
        self._vc_weight = float(c.virtual_control_weight or 10.0)
        self._sub_cache: tuple[FloatArray, ...] | None = None  # the last subproblem's linearization
        self._hess_cache: FloatArray | None = None
        self._g_backoff: FloatArray | None = None  # back-off of the extra constraints (constraint_backoff)
        self._g_backoff_next: FloatArray | None = None
        self._aids_on = True  # the gated tail aids act (``tail_aids_after``; plan() sets it per iteration)

    @classmethod
    def from_env(cls, env: Any, **overrides: Any) -> SCPPlanner:
        """A planner reading the model, params, limits, dt and weights from ``env.unwrapped.config``."""
        return cls(ScpConfig.from_env_config(_env_config(env), **overrides))

    # ----------------------------------------------------------------- helpers
    def check_state(self, name: str, x: ArrayLike) -> FloatArray:
        """Validate a joint-space state (6,) [rad, rad, m, rad/s, rad/s, m/s]."""
        arr = np.asarray(x, dtype=float)
        if arr.shape != (6,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be a finite state (6,) [q (rad, rad, m), qd], got {x!r}")
        return arr

    def initial_guess(self, x0: FloatArray, x_goal: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The configured dynamically feasible (rollout) or straight-line guess: (N+1, 6), (N, 3)."""
        c = self.config
        n = c.N
        if c.initial_guess == "straight":
            s = np.linspace(0.0, 1.0, n + 1)[:, None]
            xs = (1 - s) * x0 + s * x_goal
            xs[:, 3:] = (x_goal[:3] - x0[:3]) / (n * c.dt)
            xs[0, 3:], xs[-1, 3:] = x0[3:], x_goal[3:]
            return xs, np.zeros((n, 3))
        if c.initial_guess == "inverse_dynamics":
            return self.inverse_dynamics_guess(x0, x_goal)
        if c.torque:
            u = np.clip(gravity_torque(x0[:3], c.params), -self._umax, self._umax)
        else:
            u = np.zeros(3)
        us = np.tile(u, (n, 1))
        return self._rollout(x0, us), us

    def inverse_dynamics_guess(self, x0: FloatArray, x_goal: FloatArray) -> tuple[FloatArray, FloatArray]:
        """A dynamically feasible guess (N+1, 6), (N, 3): a quintic rest-to-rest path and its torques.

        The joint path runs from x0 to x_goal on a quintic timed so its peak speed stays within 80 % of
        ``qd_max`` (at least half, at most the whole horizon); its inverse-dynamics inputs
        u = M qdd + C + G (torque models; qdd for ``accel``) are clipped to u_max, then the TV-LQR
        closed-loop nonlinear rollout about that path (:meth:`feedback_rollout`) makes states and inputs
        agree exactly.
        """
        c = self.config
        n, dt = c.N, c.dt
        horizon = n * dt
        dq = x_goal[:3] - x0[:3]
        t_move = float(np.max(1.875 * np.abs(dq) / (0.8 * np.asarray(c.params.qd_max))))
        t_move = min(max(t_move, 0.5 * horizon), horizon)
        t = np.minimum(np.arange(n + 1) * dt / t_move, 1.0)[:, None]
        s = 10 * t**3 - 15 * t**4 + 6 * t**5
        sd = (30 * t**2 - 60 * t**3 + 30 * t**4) / t_move
        sdd = (60 * t - 180 * t**2 + 120 * t**3) / t_move**2
        q, qd, qdd = x0[:3] + s * dq, sd * dq, sdd * dq
        xs = np.concatenate((q, qd), axis=1)
        if c.torque:
            us = mass_diagonal(q[:-1], c.params, c.dynamics) * qdd[:-1] + gravity_torque(q[:-1], c.params)
            if c.dynamics == "lagrangian":
                us = us + coriolis(xs[:-1], c.params, c.dynamics)
        else:
            us = qdd[:-1]
        us = np.clip(us, -self._ubound, self._ubound)
        return self.feedback_rollout(xs, us, x0)

    def _rollout(self, x0: FloatArray, us: FloatArray) -> FloatArray:
        c = self.config
        return rollout(x0, us, c.dt, c.params, c.dynamics, c.substeps)

    def _linearize(self, xs: FloatArray, us: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        c = self.config
        if c.dynamics == "accel":
            a, b = accel_matrices(c.dt)
            n = us.shape[0]
            return np.broadcast_to(a, (n, 6, 6)), np.broadcast_to(b, (n, 6, 3)), np.zeros((n, 6))
        return linearize(xs[:-1], us, c.dt, c.params, c.dynamics, c.substeps)

    def _eval_constraints(self, xs: FloatArray, us: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        n = self.config.N
        ue = np.vstack((us, us[-1:]))
        gs, gxs, gus = [], [], []
        for con in self.config.constraints:
            g, gx, gu = con.evaluate(xs, ue)
            g, gx, gu = np.asarray(g, float), np.asarray(gx, float), np.asarray(gu, float)
            m = g.shape[1] if g.ndim == 2 else -1
            if g.shape != (n + 1, m) or gx.shape != (n + 1, m, 6) or gu.shape != (n + 1, m, 3):
                raise ValueError(
                    f"constraint {con.name!r} must return g (N+1, m), dg/dx (N+1, m, 6), dg/du (N+1, m, 3) "
                    f"with N = {n}; got {g.shape}, {gx.shape}, {gu.shape}"
                )
            gs.append(g)
            gxs.append(gx)
            gus.append(gu)
        if not gs:
            return np.zeros((n + 1, 0)), np.zeros((n + 1, 0, 6)), np.zeros((n + 1, 0, 3))
        return np.concatenate(gs, 1), np.concatenate(gxs, 1), np.concatenate(gus, 1)

    def constraint_values(self, xs: FloatArray, us: FloatArray) -> dict[str, float]:
        """Largest value over the trajectory of each constraint (<= 0 safe), by name."""
        c = self.config
        out: dict[str, float] = {
            "u_max": float(np.max(np.abs(us) - self._umax)),
            "q_range": float(max(np.max(xs[:, :3] - c.params.q_max), np.max(c.params.q_min - xs[:, :3]))),
        }
        if c.speed_limits:
            out["qd_max"] = float(np.max(np.abs(xs[:, 3:]) - np.asarray(c.params.qd_max)))
        ue = np.vstack((us, us[-1:]))
        for con in c.constraints:
            g = np.asarray(con.evaluate(xs, ue)[0], float)
            out[con.name] = float(np.max(g)) if g.size else float("-inf")
        return out

    def feedback_rollout(
        self,
        xs: FloatArray,
        us: FloatArray,
        x0: FloatArray | None = None,
        ab: tuple[FloatArray, FloatArray] | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Closed-loop nonlinear rollout about a plan (N+1, 6), (N, 3) with TV-LQR gains (P, Q, R).

        It starts from ``x0`` (6,) (default ``xs[0]``; pass the exact start, a QP's x_0 is only equal
        to solver tolerance). ``ab``: the (A (N, 6, 6), B (N, 6, 3)) to build the gains from (default:
        the linearization about xs, us).

        Returns states (N+1, 6) and the applied inputs (N, 3) (clipped to u_max); re-simulating those
        inputs with :func:`reachboom_gym.model.rollout` reproduces the states exactly.
        """
        a, b = ab if ab is not None else self._linearize(xs, us)[:2]
        gains = self._tvlqr_gains(a, b)
        self._last_gains = gains
        return self._closed_loop(xs, us, gains, x0)

    def _tvlqr_gains(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """TV-LQR gains (N, 3, 6) of the feedback rollouts for A (N, 6, 6), B (N, 6, 3) (P, feedback_q, R)."""
        c = self.config
        s = np.diag(self._p)
        r = np.diag(self._r)
        q_fb = np.diag(np.asarray(c.feedback_q if c.feedback_q is not None else c.Q, dtype=float))
        gains = np.zeros((c.N, 3, 6))
        for k in range(c.N - 1, -1, -1):
            bs = b[k].T @ s
            gains[k] = -np.linalg.solve(r + bs @ b[k], bs @ a[k])
            s = q_fb + a[k].T @ s @ (a[k] + b[k] @ gains[k])
            s = 0.5 * (s + s.T)
        return gains

    def _move_backoffs(self, polishing: bool, gap_acc: float, gap: float | None) -> bool:
        """Before a subproblem: polishing sets the back-off from the accepted iterate's tracking error
        ``gap_acc``; else (``gap`` not None) the tail aids' back-offs follow the last rollout's ``gap``.
        True if a back-off changed."""
        if polishing:
            self._set_backoff(gap_acc)
            return True
        return gap is not None and self._update_backoffs(gap)

    def _update_backoffs(self, gap: float) -> bool:
        """Move the back-offs to the last rollout's tracking error ``gap`` (``tube_backoff``,
        ``constraint_backoff``); True if one changed (the merit's back-off bands then moved too)."""
        c = self.config
        changed = False
        if self._g_backoff is not None and self._g_backoff_next is not None:
            if not np.array_equal(self._g_backoff, self._g_backoff_next):
                self._g_backoff, changed = self._g_backoff_next, True
        if c.tube_backoff and self._aids_on:
            b = np.clip(2.0 * gap, c.rollout_margin * self._half, c.tube_backoff_max * self._half)
            if not np.array_equal(b, self._b_used):
                self._b_used, changed = b, True
                lo, hi = self._xlim
                self._xmin = np.where(self._finite, lo + b, lo)
                self._xmax = np.where(self._finite, hi - b, hi)
        return changed

    def _measure_constraint_gap(self, xq: FloatArray, uq: FloatArray, xr: FloatArray, ur: FloatArray) -> None:
        """``constraint_backoff``: the next back-off of each extra constraint row, twice the largest
        change of g between the subproblem's solution (xq, uq) and its rollout (xr, ur), capped."""
        if self._g_backoff is None or not np.all(np.isfinite(xr)):
            return
        g_q = self._eval_constraints(xq, uq)[0]  # xq first: the constraint's memo then holds the rollout's
        err = np.max(np.abs(self._eval_constraints(xr, ur)[0] - g_q), axis=0)  # rows, the merit's next call
        self._g_backoff_next = np.minimum(2.0 * err, self.config.constraint_backoff_max)

    def _m_extra(self) -> int:
        """Rows per stage of the extra constraints (one evaluation on a dummy trajectory, cached)."""
        if self._m_rows is None:
            n = self.config.N
            xs = np.full((n + 1, 6), 0.1)
            self._m_rows = int(self._eval_constraints(xs, np.zeros((n, 3)))[0].shape[1])
        return self._m_rows

    def _corrected(
        self,
        x0: FloatArray,
        x_goal: FloatArray,
        old: tuple[FloatArray, FloatArray],
        sol: tuple[FloatArray, FloatArray, float],
        radius: float,
        qp_times: list[float],
    ) -> tuple[FloatArray, FloatArray, float]:
        """With ``second_order_correction``, the second-order correction of the subproblem solution
        ``sol`` (states, inputs, |v|_1) about the iterate ``old``: the same subproblem with the dynamics'
        affine term corrected by sol's nonlinear defect (its QP time is appended to ``qp_times``). The
        first solution is kept if the correction is off or its solve fails."""
        if not (self.config.second_order_correction and self._aids_on):
            return sol
        xn, un, _ = sol
        st, xc, uc, _, vc, t = self.solve_subproblem(
            x0, x_goal, old[0], old[1], radius, correction=-self.dynamics_defect(xn, un)
        )
        qp_times.append(t)
        return (xc, uc, vc) if st == "solved" else sol

    def _backtrack(
        self,
        old: tuple[FloatArray, FloatArray],
        qp: tuple[FloatArray, FloatArray],
        j_pen: float,
        predicted: float,
        x0: FloatArray,
        x_goal: FloatArray,
    ) -> tuple[FloatArray, FloatArray, float, float, float, float] | None:
        """Backtracking along a rejected subproblem step (``backtracking``; Nocedal & Yuan 1998).

        The reference moves alpha = 1/2, 1/4, ... of the way from the iterate ``old`` to the
        subproblem's solution ``qp`` and is closed-loop rolled out with the step's TV-LQR gains (no new
        subproblem). The first alpha whose merit decrease is at least ``rho1`` times alpha times the
        model's predicted decrease (by convexity the model predicts at least that much for the shorter
        step) is taken: states, inputs, merit, gap, alpha and that ratio; None if none qualifies.
        """
        c = self.config
        xs, us = old
        dx, du = qp[0] - xs, qp[1] - us
        alpha = 1.0
        for _ in range(int(c.backtracking or 0)):
            alpha *= 0.5
            xt = xs + alpha * dx
            ut = np.clip(us + alpha * du, -self._ubound, self._ubound)
            with np.errstate(all="ignore"):
                xe, ue = self._closed_loop(xt, ut, self._last_gains, x0)
            je = self._penalized_cost(xe, ue, x_goal)
            ratio = (j_pen - je) / (alpha * predicted) if predicted > 0 else -np.inf
            if np.isfinite(ratio) and ratio >= c.rho1:
                return xe, ue, je, float(np.max(np.abs(xe - xt))), alpha, float(ratio)
        return None

    def _closed_loop(
        self, xs: FloatArray, us: FloatArray, gains: FloatArray, x0: FloatArray | None
    ) -> tuple[FloatArray, FloatArray]:
        """The clipped TV-feedback nonlinear rollout about (xs, us) with given gains (N, 3, 6)."""
        c = self.config
        lo, hi = np.asarray(c.params.q_min), np.asarray(c.params.q_max)
        span = hi - lo  # diverged far outside the joint ranges: stop integrating (NaN from there on)
        return closed_loop_rollout(
            xs[0] if x0 is None else x0, xs, us, gains, self._umax, c.dt, c.params, c.dynamics, c.substeps,
            divergence_box=(lo - span, hi + span),
        )  # fmt: skip

    def _feasible_candidate(
        self, xn: FloatArray, un: FloatArray, x0: FloatArray
    ) -> tuple[FloatArray, FloatArray, float]:
        """With ``feedback_rollout``, the closed-loop rollout of a subproblem solution and its distance."""
        if not self.config.feedback_rollout:
            return xn, un, 0.0
        xr, ur = self.feedback_rollout(xn, un, x0, self._last_ab)
        return xr, ur, float(np.max(np.abs(xr - xn)))

    def _check_rollout(
        self,
        xs: FloatArray,
        us: FloatArray,
        x0: FloatArray,
        x_goal: FloatArray,
        costs: list[float],
        gap: float,
        message: str,
    ) -> tuple[FloatArray, FloatArray, str, str]:
        """A converged plan as one consistent trajectory: with ``final_rollout`` (and no per-iterate
        ``feedback_rollout``) the closed-loop rollout of the multiple-shooting plan replaces it; either
        way the plan fails if that rollout left the planned states by more than ``feedback_tol``."""
        c = self.config
        if c.final_rollout and not c.feedback_rollout:
            xr, ur = self.feedback_rollout(xs, us, x0)
            gap = float(np.max(np.abs(xr - xs))) if np.all(np.isfinite(xr)) else float("inf")
            xs, us = xr, ur
            costs.append(self._cost(xs, us, x_goal))
        if (c.feedback_rollout or c.final_rollout) and not gap <= c.feedback_tol:
            return (
                xs,
                us,
                "failed",
                f"closed-loop rollout left the converged iterate by {gap:.3g} > {c.feedback_tol:g}",
            )
        return xs, us, "converged", message

    def dynamics_defect(self, xs: FloatArray, us: FloatArray) -> FloatArray:
        """x_{k+1} - f_d(x_k, u_k), (N, 6)."""
        c = self.config
        return xs[1:] - discrete_step(xs[:-1], us, c.dt, c.params, c.dynamics, c.substeps)

    def stage_weights(self, arrival_step: int | None) -> FloatArray:
        """State-weight diagonals (N+1, 6): Q for k < arrival_step, P from there on (None: k = N)."""
        n = self.config.N
        k = n if arrival_step is None else int(arrival_step)
        if not 1 <= k <= n:
            raise ValueError(f"arrival_step must be an integer in [1, N = {n}] or None, got {arrival_step!r}")
        wx = np.tile(self._q, (n + 1, 1))
        wx[k:] = self._p
        return wx

    def _cost(self, xs: FloatArray, us: FloatArray, x_goal: FloatArray) -> float:
        """J with the current stage weights (the paper's J when arrival_step is None)."""
        return float(np.sum(self._wcur * (xs - x_goal) ** 2) + np.sum(self._r * us**2))

    def _penalized_cost(self, xs: FloatArray, us: FloatArray, x_goal: FloatArray) -> float:
        lam, lam_s = self._vc_weight, self._lam_s
        if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(us))):
            return float("inf")  # a diverged rollout: rejected by the ratio test
        j = self._cost(xs, us, x_goal)
        if self.config.virtual_control:
            j += lam * float(np.sum(np.abs(self.dynamics_defect(xs, us))))
        if self.config.constraints:
            g = self._eval_constraints(xs, us)[0]
            j += lam_s * float(np.sum(np.maximum(g, 0.0)))
            if self._g_backoff is not None:  # the back-off band of the extra constraints (small weight)
                j += self.config.margin_weight * float(np.sum(np.maximum(g + self._g_backoff, 0.0)))
        if self.config.soft_state_bounds:  # exactly what the subproblem's soft rows charge
            v_true, v_qp = self._bound_violations(xs)
            j += lam_s * v_true + self.config.margin_weight * v_qp
        elif self.config.feedback_rollout:  # a rollout may leave the state bounds the QP enforced
            over = np.maximum(xs[1:] - self._xlim[1], 0.0) + np.maximum(self._xlim[0] - xs[1:], 0.0)
            j += lam_s * float(np.sum(over))
        return j if np.isfinite(j) else float("inf")  # a diverged rollout is rejected by the ratio test

    # ----------------------------------------------------------------- subproblem
    def _ensure_qp(self, m: int) -> SparseScpQP:
        c = self.config
        if self._qp is None or self._qp.m != m:
            if c.dynamics == "accel":
                a, b = accel_matrices(c.dt)
                a_mask, b_mask = a != 0, b != 0
            else:
                a_mask, b_mask = np.ones((6, 6), bool), np.ones((6, 3), bool)
            g_mask = np.ones((m, 9), bool)
            if c.soft_state_bounds:  # the state-limit rows (the last 12) touch one state entry each
                g_mask[m - 12 :] = False
                g_mask[m - 12 :, :6] = np.vstack((np.eye(6, dtype=bool),) * 2)
            cls = _BlockHessianQP if c.second_order else _MaskedRowsQP
            self._qp = cls(
                c.N,
                m,
                bool(c.virtual_control),
                bool(c.virtual_control),
                a_mask,
                b_mask,
                c.solver,
                float(c.solver_eps or 1e-9),
                g_mask=g_mask,
            )
            self._set_static_cost(self._qp)
        return self._qp

    def _lagrangian_hessian(
        self, xs: FloatArray, us: FloatArray, a: FloatArray, x_goal: FloatArray
    ) -> FloatArray:
        """PSD stage blocks (N, 9, 9) of the Lagrangian curvature sum_i lambda_{k+1,i} d2 f_d,i / dz_k^2.

        z_k = (x_k, u_k). The multipliers lambda are the previous subproblem's duals of its dynamics rows
        (bounded by the virtual-control weight; an open-loop costate recursion would blow up on the
        unstable loaded boom, measured 1e7 on earth), none on the first subproblem; the second
        derivatives of the RK4 map come from forward differences of its exact Jacobians (one batched
        :func:`linearize` call). Each block is projected onto the PSD cone (negative eigenvalues set to
        zero), so the subproblem stays convex. ``second_order``: without this term the convex model
        misses the curvature that the gravity-loaded dynamics add, and the SCvx ratio settles near 0.5
        at a small radius (measured: J falling ~0.5 % per iteration in the earth suite's tail).
        """
        c = self.config
        n = c.N
        qp = self._qp
        y = getattr(qp, "last_y", None)
        if y is None or y.shape != (6 * (n + 1),) or not np.all(np.isfinite(y)):
            return np.zeros((n, 9, 9))  # no multipliers yet (first subproblem): first order
        lam = np.zeros((n + 1, 6))
        lam[1:] = -y[6:].reshape(n, 6)  # PIQP's y of the rows x_{k+1} - A x_k - B u_k - v = c
        z = np.concatenate((xs[:-1], us), axis=1)  # (N, 9)
        eps = 1e-6 * np.maximum(1.0, np.abs(z))  # (N, 9)
        zp = np.repeat(z[:, None, :], 9, axis=1)  # (N, 9 perturbations, 9)
        idx = np.arange(9)
        zp[:, idx, idx] += eps
        ap, bp, _ = linearize(zp[..., :6].reshape(-1, 6), zp[..., 6:].reshape(-1, 3), c.dt, c.params,
                              c.dynamics, c.substeps)  # fmt: skip
        jp = np.concatenate((ap, bp), axis=2).reshape(n, 9, 6, 9)  # [k, j, row, col]
        _, b0 = self._last_ab
        j0 = np.concatenate((a, b0), axis=2)  # (N, 6, 9)
        g0 = np.einsum("kr,krc->kc", lam[1:], j0)  # (N, 9)
        gp = np.einsum("kr,kjrc->kjc", lam[1:], jp)  # (N, 9, 9)
        hess = (gp - g0[:, None, :]) / eps[:, :, None]
        hess = 0.5 * (hess + np.swapaxes(hess, 1, 2))
        ev, vec = np.linalg.eigh(hess)
        return np.einsum("kij,kj,klj->kil", vec, np.maximum(ev, 0.0), vec)

    def _set_static_cost(self, qp: SparseScpQP) -> None:
        c = self.config
        hd = np.zeros(qp.n)
        wx = np.tile(self._q, (c.N + 1, 1))
        wx[-1] = self._p
        hd[: qp.nx] = 2 * wx.ravel()
        hd[qp.iu : qp.iu + qp.nu] = 2 * np.tile(self._r, c.N)
        self._hdiag, self._wx = hd, wx

    def _bounds(self, xs: FloatArray, us: FloatArray, radius: float) -> tuple[FloatArray, FloatArray]:
        if self.config.soft_state_bounds:
            # the QP's (backed-off) limits, widened to contain the iterate so that the zero step is
            # feasible (an iterate is a rollout and may sit a hair beyond them); the true limits are
            # soft rows (see _soft_bound_rows), charged exactly like in the merit
            upper = self._soft_upper(xs)  # the nearer side is soft rows, the far side a hard bound
            xlo = np.where(upper, np.maximum(xs - radius, np.minimum(self._xmin, xs)), xs - radius)
            xhi = np.where(upper, xs + radius, np.minimum(xs + radius, np.maximum(self._xmax, xs)))
            ub = np.maximum(self._ubound, np.abs(us))
            uc = us
        else:
            ub = np.broadcast_to(self._ubound, us.shape)
            uc = np.clip(us, -self._ubound, self._ubound)
            xc = np.clip(xs, self._xmin, self._xmax)  # trust-region centre inside the limits
            xlo = np.maximum(xc - radius, self._xmin)
            xhi = np.minimum(xc + radius, self._xmax)
        xlo[0], xhi[0] = -np.inf, np.inf  # x_0 is pinned by an equality row
        ru = radius * self._input_trust_scale(xs)
        ulo = np.maximum(uc - ru, -ub)
        uhi = np.minimum(uc + ru, ub)
        return np.concatenate((xlo.ravel(), ulo.ravel())), np.concatenate((xhi.ravel(), uhi.ravel()))

    def _reset_plan_state(self) -> None:
        """Per-call state of :meth:`plan`: trace, curvature scale, multipliers, back-off, slack weight."""
        self.last_trace = []
        self._g_backoff = np.zeros(self._m_extra()) if self.config.constraint_backoff else None
        self._g_backoff_next = None
        self._hess_scale = 1.0
        self._model_scale = 1.0
        if isinstance(self._qp, _BlockHessianQP):
            self._qp.last_y = None  # the previous plan's multipliers belong to another problem
        if self.config.soft_state_bounds:
            self._set_backoff(np.inf)  # the full rollout_margin
        self._lam_s = self._slack_weight

    def _stationary(
        self, settled: bool, predicted: float, j_pen: float, step_tr: float, r_used: float
    ) -> bool:
        """SCvx stationarity: the convex model, its trust region inactive, predicts almost no decrease;
        and a small cost change only counts when the model agrees (not merely a small radius)."""
        c = self.config
        stationary = (
            predicted <= c.cost_tol + c.stationarity_tol * abs(j_pen) and step_tr < (1.0 - 1e-3) * r_used
        )
        return bool((settled and predicted < c.cost_tol) or stationary)

    def _raise_penalty(self, xs: FloatArray, us: FloatArray) -> bool:
        """At a stationary point still beyond a true limit the L1 penalty is below that limit's multiplier
        (not exact, e.g. a goal outside the joint range): raise it x10 (as exact-penalty SQP does)."""
        c = self.config
        if (
            c.soft_state_bounds
            and self._violation(xs, us) > c.virtual_control_tol * c.N
            and self._lam_s < 1e5
        ):
            self._lam_s *= 10.0
            return True
        return False

    def _ratio(self, j_pen: float, lin: float, j_pen_new: float) -> float:
        """SCvx ratio of actual to predicted decrease of the merit (-inf: reject)."""
        c = self.config
        predicted, actual = j_pen - lin, j_pen - j_pen_new
        tiny = c.cost_tol * max(1.0, abs(j_pen)) * 1e-3
        if predicted <= tiny:  # the model predicts no decrease: stationary; accept unless it got worse
            # (without soft state bounds a first iterate beyond the QP's hard bounds makes the model
            # inconsistent, predicted < 0, and such a step is taken as the old rule did)
            ratio = 1.0 if actual >= -tiny or not c.soft_state_bounds else -np.inf
        else:
            ratio = actual / predicted
        return ratio if np.isfinite(ratio) else -np.inf

    def _next_radius(self, ratio: float, radius: float, step_tr: float) -> float:
        """The SCvx radius update (and the second-order term's scale, see ``curvature_high``)."""
        c = self.config
        if ratio < c.rho0:  # reject: shrink below the step taken (a radius the step did not reach would
            # return the same step again); below trust_radius_min means collapse
            f = c.trust_shrink
            if c.shrink_interpolation:  # the minimizer of the quadratic through the merit along the step
                a = 0.5 / (1.0 - ratio) if np.isfinite(ratio) else 0.0
                f = min(max(a, min(c.shrink_min, c.trust_shrink)), c.trust_shrink)
            return max(min(radius, step_tr) * f, c.trust_radius_min * 0.999)
        if c.second_order and step_tr < (1.0 - 1e-3) * radius:  # the model's own curvature limited the
            # step: fit the curvature scale to the ratio (over-curved -> ratio > 1)
            if ratio > c.curvature_high:
                if c.model_scaling and self._hess_scale < c.model_scale_min:
                    self._model_scale = max(0.5 * self._model_scale, c.model_scale_min)
                else:
                    self._hess_scale *= 0.5
            elif ratio < c.rho2:
                if self._model_scale < 1.0:
                    self._model_scale = min(1.0, 2.0 * self._model_scale)
                else:
                    self._hess_scale = min(1.0, 2.0 * self._hess_scale)
        if ratio < c.rho1:
            return max(radius * c.trust_shrink, c.trust_radius_min)
        if ratio >= c.rho2:
            return min(radius * c.trust_grow, c.trust_radius_max)
        return radius

    def _trust_step(self, xs: FloatArray, us: FloatArray, xn: FloatArray, un: FloatArray) -> float:
        """Infinity norm of a subproblem step in trust-region units (inputs divided by their scale)."""
        du = np.abs(un - us) / self._input_trust_scale(xs)
        return max(float(np.max(np.abs(xn[1:] - xs[1:]))), float(np.max(du)))

    def _backoff(self, gap: float) -> FloatArray:
        c = self.config
        lo = max(c.limit_margin, min(c.rollout_margin_min, c.rollout_margin))
        return np.clip(2.0 * gap, lo * self._half, c.rollout_margin * self._half)

    def _backoff_loose(self, gap: float) -> bool:
        """Whether the QP's back-off is over twice what the latest rollout's tracking error needs (a
        plan on backed-off limits costs more than the true optimum: 0.14 % on the paper task at 1e-3)."""
        return bool(self.config.soft_state_bounds and np.any(self._b_used > 2.0 * self._backoff(gap) + 1e-15))

    def _set_backoff(self, gap: float) -> None:
        """The QP's state limits backed off by 2 gap (the rollouts' tracking error), within
        [rollout_margin_min, rollout_margin] of each half-range (``soft_state_bounds`` only)."""
        b = self._backoff(gap)
        self._b_used = b
        lo, hi = self._xlim
        self._xmin = np.where(self._finite, lo + b, lo)
        self._xmax = np.where(self._finite, hi - b, hi)

    def _soft_upper(self, xs: FloatArray) -> NDArray[np.bool_]:
        """(N+1, 6): True where the iterate is nearer the upper state limit (whose row is then soft)."""
        fin = np.isfinite(self._xmin) & np.isfinite(self._xmax)
        mid = 0.5 * (np.where(fin, self._xmin, 0.0) + np.where(fin, self._xmax, 0.0))
        return np.broadcast_to(xs >= mid, xs.shape)

    def _soft_bound_rows(self, xs: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The state limits as L1-penalized rows g = x_i - x_max or x_min - x_i <= 0 (``soft_state_bounds``).

        One row per state component and stage (N+1, 6): the side of the limit the iterate is nearer.
        With feedback rollouts an iterate can sit a little beyond a speed limit the QP enforced (the
        LQR feedback does not know the limits); as hard QP bounds the subproblem then had to jump back
        inside with virtual control, its model cost charged nothing for the violation the merit charges,
        and the ratio test rejected every step however small (measured: trust-region collapse on
        earth). Soft rows with the merit's own penalty make the model agree with the merit at the
        iterate, as SCvx needs. An infinite limit gives an empty row (0 <= 1).
        """
        upper = self._soft_upper(xs)
        sign = np.where(upper, 1.0, -1.0)
        n1 = xs.shape[0]
        gs, gxs = [], []
        idx = np.arange(6)
        for lo, hi in (self._xlim, (self._xmin, self._xmax)):
            lim = np.where(upper, hi, lo)
            fin = np.isfinite(lim)
            gs.append(np.where(fin, sign * (xs - np.where(fin, lim, 0.0)), -1.0))
            gx = np.zeros((n1, 6, 6))
            gx[:, idx, idx] = np.where(fin, sign, 0.0)
            gxs.append(gx)
        return np.concatenate(gs, 1), np.concatenate(gxs, 1), np.zeros((n1, 12, 3))

    def _violation(self, xs: FloatArray, us: FloatArray) -> float:
        """Sum over the trajectory of the violations of the true state limits and extra constraints."""
        total = self._bound_violations(xs)[0]
        if self.config.constraints:
            total += float(np.sum(np.maximum(self._eval_constraints(xs, us)[0], 0.0)))
        return total

    def _bound_violations(self, xs: FloatArray) -> tuple[float, float]:
        """Sums over the trajectory of the violations of the true and of the backed-off state limits."""
        true = np.maximum(xs - self._xlim[1], 0.0) + np.maximum(self._xlim[0] - xs, 0.0)
        qp = np.maximum(xs - self._xmax, 0.0) + np.maximum(self._xmin - xs, 0.0)
        return float(np.sum(true)), float(np.sum(qp))

    def _input_trust_scale(self, xs: FloatArray) -> FloatArray | float:
        """Per-input trust-region scale (N, 3): M_ii(q_k) / dt for torque models (``input_trust_scaling``).

        A torque change dtau changes the joint speed over one period by dtau dt / M_ii, so this makes the
        input radius the torque that moves qd by the state radius: the theta1 inertia varies ~50x with
        theta2 and d3 (it is only the armature when the boom lies along the z1 axis), and an unscaled
        radius in N*m lets theta1dd = tau1 / M_11 jump far outside where the linearization holds.
        """
        c = self.config
        if not (c.torque and c.input_trust_scaling):
            return 1.0
        return mass_diagonal(xs[:-1, :3], c.params, c.dynamics) / c.dt

    def _linear_model(
        self, xs: FloatArray, us: FloatArray, correction: FloatArray | None
    ) -> tuple[FloatArray, ...]:
        """Linearization about (xs, us): A (N, 6, 6), B (N, 6, 3), c (N, 6) of the dynamics and the
        constraint rows g, Gx, Gu (N+1, m, .) (extra constraints, their back-off copies, the soft state
        limits). With ``correction`` (N, 6): the previous call's, with c + correction (no re-evaluation)."""
        c = self.config
        if correction is not None and self._sub_cache is not None:
            a, b, cc, g, gx, gu = self._sub_cache
            self._last_ab = (a, b)
            return a, b, cc + correction, g, gx, gu
        a, b, cc = self._linearize(xs, us)
        g, gx, gu = self._eval_constraints(xs, us)
        if self._g_backoff is not None:  # the same rows backed off (charged at margin_weight)
            g, gx, gu = (
                np.concatenate((g, g + self._g_backoff), 1),
                np.concatenate((gx, gx), 1),
                np.concatenate((gu, gu), 1),
            )
        if c.soft_state_bounds:
            gb, gbx, gbu = self._soft_bound_rows(xs)
            g, gx, gu = np.concatenate((g, gb), 1), np.concatenate((gx, gbx), 1), np.concatenate((gu, gbu), 1)
        self._sub_cache = (a, b, cc, g, gx, gu)
        self._hess_cache = None
        self._last_ab = (a, b)
        return a, b, cc, g, gx, gu

    def _set_qp_cost(
        self,
        qp: SparseScpQP,
        xs: FloatArray,
        us: FloatArray,
        x_goal: FloatArray,
        a: FloatArray,
        h: FloatArray,
        reuse: bool,
    ) -> FloatArray | None:
        """Write the QP's Hessian and linear term h (n,) (penalties already in h) about the iterate:
        the cost's exact Hessian (scaled by ``model_scaling``'s factor, its gradient kept exact) plus the
        second-order blocks (``reuse``: the previous call's blocks). Returns the blocks (N, 9, 9) or None."""
        hd = self._hdiag.copy()
        hd[: qp.nx] = 2 * self._wcur.ravel()
        sig = self._model_scale
        if sig < 1.0:  # the cost's curvature scaled by sig, its gradient at the iterate kept exact
            h[: qp.nx] += (1.0 - sig) * hd[: qp.nx] * (xs - x_goal).ravel()
            h[qp.iu : qp.iu + qp.nu] += (1.0 - sig) * hd[qp.iu : qp.iu + qp.nu] * us.ravel()
            hd[: qp.iu + qp.nu] *= sig
        if not isinstance(qp, _BlockHessianQP):
            qp.set_cost(hd, h)
            return None
        if not reuse or self._hess_cache is None:
            self._hess_cache = self._hess_scale * self._lagrangian_hessian(xs, us, a, x_goal)
        hess = sig * self._hess_cache
        zbar = np.concatenate((xs[:-1] - x_goal, us), axis=1)  # (N, 9), QP coordinates
        hz = np.einsum("kij,kj->ki", hess, zbar)
        h[: qp.nx - 6] -= hz[:, :6].ravel()
        h[qp.iu : qp.iu + qp.nu] -= hz[:, 6:].ravel()
        qp.set_block_cost(hd, hess, h)
        return hess

    def _curvature_terms(
        self, xs: FloatArray, us: FloatArray, xn: FloatArray, un: FloatArray, hess: FloatArray | None
    ) -> float:
        """What the QP's model adds to J + penalties at its solution (xn, un) for a step from (xs, us):
        the second-order blocks' term, minus the cost curvature ``model_scaling`` took out."""
        out = 0.0
        if hess is not None:
            dz = np.concatenate((xn[:-1] - xs[:-1], un - us), axis=1)
            out += 0.5 * float(np.einsum("ki,kij,kj->", dz, hess, dz))
        if self._model_scale < 1.0:
            dx, du = xn - xs, un - us
            out -= (1.0 - self._model_scale) * float(np.sum(self._wcur * dx**2) + np.sum(self._r * du**2))
        return out

    def solve_subproblem(
        self,
        x0: FloatArray,
        x_goal: FloatArray,
        xs: FloatArray,
        us: FloatArray,
        radius: float,
        weight: float | None = None,
        correction: FloatArray | None = None,
    ) -> tuple[str, FloatArray, FloatArray, float, float, float]:
        """Solve one convex subproblem about (xs, us): status, x (N+1, 6), u (N, 3), L, |v|_1, time.

        ``weight``: virtual-control / slack penalty of this solve (None: ``virtual_control_weight``).
        ``correction``: (N, 6) added to the dynamics rows' affine term, everything else (linearization,
        constraint rows, curvature blocks) as in the previous call about the same iterate: the
        second-order correction subproblem (see ``second_order_correction``).
        """
        c = self.config
        lam = self._vc_weight if weight is None else float(weight)
        lam_s = self._lam_s if weight is None else float(weight)
        a, b, cc, g, gx, gu = self._linear_model(xs, us, correction)
        m = g.shape[1]
        ue = np.vstack((us, us[-1:]))
        rhs = -g + np.einsum("kmi,ki->km", gx, xs) + np.einsum("kmi,ki->km", gu, ue)
        lo, hi = self._bounds(xs, us, radius)
        if c.solver in ("cvxpy", "cvxpy_rebuild"):
            from policies.scp_cvxpy import CvxpySubproblem

            if self._ref is None or self._ref.m != m:
                sw = np.full(m, self._slack_weight)
                clean = m
                if c.soft_state_bounds:
                    sw[m - 6 :], clean = c.margin_weight, m - 6
                self._ref = CvxpySubproblem(
                    c, m, rebuild=c.solver == "cvxpy_rebuild", slack_weights=sw, clean_rows=clean
                )
            st, xn, un, vn, t = self._ref.solve(a, b, cc, x0, x_goal, gx, gu, rhs, lo, hi, self._wcur)
            penalty = self._ref.last_penalty
        else:
            qp = self._ensure_qp(m)
            # unknowns are deviations from the goal, dx_k = x_k - x_g: the QP's objective is then J
            # itself (no large constant x_g^T P x_g to cancel), so solver tolerances act on J
            cc_d = cc + np.einsum("kij,j->ki", a, x_goal) - x_goal
            qp.set_dynamics(a, b, cc_d, x0 - x_goal)
            qp.set_constraints(gx, gu, rhs - np.einsum("kmi,i->km", gx, x_goal))
            shift = np.concatenate((np.tile(x_goal, c.N + 1), np.zeros(qp.nu)))
            h = np.zeros(qp.n)
            if qp.nv:
                h[qp.ivp : qp.is_] = lam
            if qp.ns:
                h[qp.is_ :] = lam_s
                if c.soft_state_bounds and weight is None:  # the backed-off limits' rows (the last 6)
                    h[qp.is_ :].reshape(c.N + 1, m)[:, m - 6 :] = c.margin_weight
                    if self._g_backoff is not None:
                        mc = self._g_backoff.size
                        h[qp.is_ :].reshape(c.N + 1, m)[:, mc : 2 * mc] = c.margin_weight
            hess = self._set_qp_cost(qp, xs, us, x_goal, a, h, reuse=correction is not None)
            qp.set_bounds(lo - shift, hi - shift)
            warm = self.last_qp_solution if c.solver == "osqp" else None
            sol = qp.solve(warm if warm is not None and warm.shape == (qp.n,) else None)
            st, t = sol.status, sol.solve_time
            if st != "solved":
                return st, xs, us, float("nan"), float("nan"), t
            z = sol.z
            self.last_qp_solution = z
            xn = z[: qp.nx].reshape(c.N + 1, 6) + x_goal
            un = z[qp.iu : qp.iu + qp.nu].reshape(c.N, 3)
            v_sum, sl = float(np.sum(z[qp.ivp : qp.is_])), z[qp.is_ :]
            penalty = lam * v_sum + float(h[qp.is_ :] @ sl)
            if c.soft_state_bounds and qp.ns:  # inside the true limits is clean: not the margin rows
                sl = sl.reshape(c.N + 1, m)[:, : m - 6]
                if self._g_backoff is not None:
                    mc = self._g_backoff.size
                    sl = np.concatenate((sl[:, :mc], sl[:, 2 * mc :]), axis=1)
            vn = v_sum + float(np.sum(sl))
        if st != "solved":
            return st, xs, us, float("nan"), float("nan"), t
        xn[0] = x0  # pinned by an equality; remove the solver's round-off
        lin = self._cost(xn, un, x_goal) + penalty
        if c.solver not in ("cvxpy", "cvxpy_rebuild"):
            lin += self._curvature_terms(xs, us, xn, un, hess)
        return st, xn, un, lin, vn, t

    def _plan_args(
        self,
        x0: ArrayLike,
        x_goal: ArrayLike,
        initial: tuple[ArrayLike, ArrayLike] | None,
        max_iterations: int | None,
        trust_radius: float | None,
        arrival_step: int | None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, int, float, FloatArray]:
        """Validated arguments of :meth:`plan` (raises ``ValueError`` before any state changes)."""
        c = self.config
        weights = self.stage_weights(arrival_step)
        x0 = self.check_state("x0", x0)
        x_goal = self.check_state("x_goal", x_goal)
        iters_cap = c.max_iterations if max_iterations is None else int(max_iterations)
        if iters_cap < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations!r}")
        radius = c.trust_radius if trust_radius is None else float(trust_radius)
        if not (np.isfinite(radius) and c.trust_radius_min <= radius <= c.trust_radius_max):
            raise ValueError(
                f"trust_radius must be in [{c.trust_radius_min}, {c.trust_radius_max}], got {trust_radius!r}"
            )
        if initial is None:
            xs, us = self.initial_guess(x0, x_goal)
        else:
            xs, us = (np.array(v, dtype=float) for v in initial)
            if xs.shape != (c.N + 1, 6) or us.shape != (c.N, 3):
                raise ValueError(
                    f"initial guess must be states ({c.N + 1}, 6) and inputs ({c.N}, 3), "
                    f"got {xs.shape}, {us.shape}"
                )
            if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(us))):
                raise ValueError("initial guess must be finite (got NaN or inf)")
            xs[0] = x0
        return x0, x_goal, xs, us, iters_cap, radius, weights

    # ----------------------------------------------------------------- the loop
    def rti_step(
        self,
        x0: ArrayLike,
        x_goal: ArrayLike,
        initial: tuple[ArrayLike, ArrayLike],
        trust_radius: float | None = None,
        virtual_control_weight: float | None = None,
        arrival_step: int | None = None,
    ) -> ScpResult:
        """One real-time iteration (RTI, for MPC): linearize about ``initial``, solve one QP, take it.

        No ratio test, no trust-region update and no closed-loop rollout: the QP's solution (states
        (N+1, 6), inputs (N, 3)) is returned as is, with status ``max_iterations`` (one iteration of an
        unfinished SCP) or ``infeasible`` / ``failed`` (then the states and inputs are ``initial``).

        Args:
            x0: measured state (6,) [rad, rad, m, rad/s, rad/s, m/s].
            x_goal: goal state (6,).
            initial: the shifted previous plan, states (N+1, 6) and inputs (N, 3).
            trust_radius: the fixed radius (None: ``config.trust_radius``).
            virtual_control_weight: penalty of this step's virtual control (None: the config's).
            arrival_step: as in :meth:`plan`.
        """
        t_start = time.perf_counter()
        x0, x_goal, xs, us, _, radius, weights = self._plan_args(
            x0, x_goal, initial, 1, trust_radius, arrival_step
        )
        self._wcur = weights
        us = np.clip(us, -self._ubound, self._ubound)
        st, xn, un, _lin, vn, t = self.solve_subproblem(x0, x_goal, xs, us, radius, virtual_control_weight)
        if st == "solved":
            xs, us = xn, un
        res = _rti_result(self, (st, xs, us, x_goal, radius, t_start, t))
        return replace(res, virtual_control_norm=vn if st == "solved" else float("nan"))

    def plan(
        self,
        x0: ArrayLike,
        x_goal: ArrayLike,
        initial: tuple[ArrayLike, ArrayLike] | None = None,
        max_iterations: int | None = None,
        trust_radius: float | None = None,
        arrival_step: int | None = None,
    ) -> ScpResult:
        """Plan from x0 (6,) to x_goal (6,) (joint space [q, qd]).

        Args:
            x0: start state [rad, rad, m, rad/s, rad/s, m/s].
            x_goal: goal state, same units.
            initial: optional guess (states (N+1, 6), inputs (N, 3)); its first state is replaced by x0.
            max_iterations: override of ``config.max_iterations`` for this call (e.g. 1 for RTI).
            trust_radius: starting radius for this call (e.g. the previous MPC step's
                ``next_trust_radius``); None: ``config.trust_radius``.
            arrival_step: stages k >= arrival_step get the terminal weight P (arrive by then and
                hold; a shrinking-horizon MPC counts it down); None: only k = N (the paper's J).
                ``costs`` then use these weights.

        Returns:
            An :class:`ScpResult`; check ``status`` (only ``converged`` is a finished plan).
        """
        t_start = time.perf_counter()
        c = self.config
        x0, x_goal, xs, us, iters_cap, radius, weights = self._plan_args(
            x0, x_goal, initial, max_iterations, trust_radius, arrival_step
        )
        self._wcur = weights
        us = np.clip(us, -self._ubound, self._ubound)
        adaptive = c.trust_region == "adaptive"
        # (not with OSQP: ADMM's answer is only eps-accurate, so "inside the trust region" proves nothing)
        exact_model = c.stop_when_exact and c.dynamics == "accel" and not c.constraints and c.solver != "osqp"
        self._reset_plan_state()
        j_pen = self._penalized_cost(xs, us, x_goal) if adaptive else float("nan")
        gap_acc, polishing = np.inf, False
        j_prev = float("nan")
        costs: list[float] = []
        radii: list[float] = []
        qp_times: list[float] = []
        vnorm = 0.0
        status, message = "max_iterations", f"stopped after {iters_cap} iterations"
        gap = 0.0
        it = 0
        while it < iters_cap:
            it += 1
            self._aids_on = it > c.tail_aids_after
            radii.append(radius)
            r_used = radius
            if self._move_backoffs(polishing, gap_acc, gap if adaptive and it > 1 else None):
                j_pen = self._penalized_cost(xs, us, x_goal)  # the merit's back-off bands moved with them
            st, xn, un, lin, vn, t = self.solve_subproblem(x0, x_goal, xs, us, radius)
            qp_times.append(t)
            if st != "solved":
                status = "infeasible" if st == "infeasible" else "failed"
                message = f"subproblem {it} {st} (trust radius {radius:g})"
                break
            step_tr = self._trust_step(xs, us, xn, un)
            xq, uq, vn = self._corrected(x0, x_goal, (xs, us), (xn, un, vn), radius, qp_times)
            xn, un, gap = self._feasible_candidate(xq, uq, x0)
            self._measure_constraint_gap(xq, uq, xn, un)
            step = max(float(np.max(np.abs(xn - xs))), float(np.max(np.abs(un - us))))
            j_new = self._cost(xn, un, x_goal)
            if adaptive:
                j_pen_new = self._penalized_cost(xn, un, x_goal)
                predicted = j_pen - lin
                ratio = self._ratio(j_pen, lin, j_pen_new)
                self.last_trace.append(
                    {"it": it, "radius": r_used, "ratio": ratio, "j": j_new, "j_pen": j_pen_new,
                     "predicted": predicted, "actual": j_pen - j_pen_new, "v": vn, "step": step, "gap": gap}
                )  # fmt: skip
                radius = self._next_radius(ratio, radius, step_tr)
                bt = (
                    self._backtrack((xs, us), (xq, uq), j_pen, predicted, x0, x_goal)
                    if ratio < c.rho0
                    else None
                )
                if bt is not None:  # a shorter step along the same direction: accepted
                    xn, un, j_pen_new, gap, alpha, ratio = bt
                    radius = max(alpha * step_tr, c.trust_radius_min)
                    j_new = self._cost(xn, un, x_goal)
                    step = max(float(np.max(np.abs(xn - xs))), float(np.max(np.abs(un - us))))
                    self.last_trace[-1].update(j=j_new, j_pen=j_pen_new, actual=j_pen - j_pen_new,
                                               alpha=alpha, ratio=ratio)  # fmt: skip
                if ratio < c.rho0:  # rejected
                    if radius < c.trust_radius_min:
                        status, message = "failed", f"trust region collapsed below {c.trust_radius_min:g}"
                        break
                    continue
                j_pen = j_pen_new
                gap_acc = gap
            xs, us, vnorm = xn, un, vn
            costs.append(j_new)
            clean = vnorm <= c.virtual_control_tol * c.N
            if adaptive:  # the accepted iterate itself must be within the limits (a rollout may leave them)
                clean = clean and self._violation(xs, us) <= c.virtual_control_tol * c.N
            moved_little = step < c.step_tol
            settled = np.isfinite(j_prev) and abs(j_new - j_prev) < c.cost_tol
            if adaptive:
                settled = self._stationary(settled, predicted, j_pen, step_tr, r_used)
                if (settled or moved_little) and not clean and self._raise_penalty(xs, us):
                    j_pen = self._penalized_cost(xs, us, x_goal)
            j_prev = j_new
            if clean and (settled or moved_little):
                if c.polish and adaptive and self._backoff_loose(gap_acc):  # converged on backed-off limits
                    polishing = True  # with the back-off the tracking error needs (cheaper plan)
                else:
                    status, message = "converged", f"converged in {it} iterations"
                    break
            if clean and exact_model and step < r_used * (1.0 - 1e-6):
                status, message = "converged", f"converged in {it} iterations (trust region inactive, exact)"
                break
        if status == "converged":
            xs, us, status, message = self._check_rollout(xs, us, x0, x_goal, costs, gap, message)
        defect = float(np.max(np.abs(self.dynamics_defect(xs, us)))) if xs.size else float("nan")
        return ScpResult(
            status=status,
            states=xs,
            inputs=us,
            costs=costs,
            iterations=it,
            solve_time=time.perf_counter() - t_start,
            constraint_max=self.constraint_values(xs, us),
            virtual_control_norm=vnorm,
            dynamics_defect=defect,
            trust_radii=radii,
            next_trust_radius=radius,
            qp_times=qp_times,
            message=message,
        )


def _rti_result(planner: SCPPlanner, args: tuple[Any, ...]) -> ScpResult:
    st, xs, us, x_goal, radius, t_start, qp_time = args
    p = planner
    if st != "solved":
        status, message = ("infeasible" if st == "infeasible" else "failed"), f"RTI subproblem {st}"
    else:
        status, message = "max_iterations", "one real-time iteration (RTI)"
    return ScpResult(
        status=status,
        states=xs,
        inputs=us,
        costs=[p._cost(xs, us, x_goal)],
        iterations=1,
        solve_time=time.perf_counter() - t_start,
        constraint_max=p.constraint_values(xs, us),
        virtual_control_norm=float("nan"),
        dynamics_defect=float(np.max(np.abs(p.dynamics_defect(xs, us)))),
        trust_radii=[radius],
        next_trust_radius=radius,
        qp_times=[qp_time],
        message=message,
    )


def _env_config(env: Any) -> EnvConfig:
    cfg = getattr(getattr(env, "unwrapped", env), "config", None)
    if not isinstance(cfg, EnvConfig):
        raise ValueError(f"from_env needs an env whose unwrapped.config is an EnvConfig, got {type(cfg)!r}")
    return cfg


class _MaskedRowsQP(SparseScpQP):
    """:class:`policies.qp.SparseScpQP` whose constraint rows store only their structural non-zeros.

    ``g_mask`` (m, 9): which of a row's (x_k (6), u_k (3)) entries can be non-zero, per row of a stage
    (the soft state-limit rows touch one state each; as dense rows they made PIQP's solve 2.5x slower
    on the paper task, measured 52 vs 21 ms).
    """

    def __init__(self, *args: Any, g_mask: NDArray[np.bool_] | None = None, **kwargs: Any) -> None:
        m = int(args[1]) if len(args) > 1 else int(kwargs["n_con"])
        self._g_mask = np.ones((m, 9), bool) if g_mask is None else np.asarray(g_mask, bool)
        if self._g_mask.shape != (m, 9):
            raise ValueError(f"g_mask must be ({m}, 9), got {self._g_mask.shape}")
        super().__init__(*args, **kwargs)

    def _build_inequalities(self) -> None:
        n, m = self.N, self.m
        rn = m * (n + 1)
        ks = np.repeat(np.arange(n + 1), m)  # stage of each row
        r = np.arange(rn)
        ku = np.minimum(ks, n - 1)  # the last stage reuses u_{N-1}
        cols_all = np.concatenate(
            (self.ix + 6 * ks[:, None] + np.arange(6), self.iu + 3 * ku[:, None] + np.arange(3)), axis=1
        )  # (rows, 9)
        sel = self._g_mask[np.tile(np.arange(m), n + 1)] if m else np.zeros((0, 9), bool)
        self._g_sel = sel
        rows = [np.broadcast_to(r[:, None], (rn, 9))[sel]]
        cols = [cols_all[sel]]
        vals = [np.zeros(int(sel.sum()))]
        if self.ns:
            rows.append(r)
            cols.append(self.is_ + r)
            vals.append(-np.ones(rn))
        self._g_rows = np.concatenate(rows)
        self._g_cols = np.concatenate(cols)
        self._g_vals = np.concatenate(vals)
        self.G = _Pattern(self._g_rows, self._g_cols, (rn, self.n))
        self.G.set(self._g_vals)

    def set_constraints(self, gx: FloatArray, gu: FloatArray, rhs: FloatArray) -> None:
        """Write Gx (N+1, m, 6), Gu (N+1, m, 3) (entries outside ``g_mask`` must be 0) and rhs (N+1, m)."""
        if self.m == 0:
            return
        full = np.concatenate((gx.reshape(-1, 6), gu.reshape(-1, 3)), axis=1)
        k = int(self._g_sel.sum())
        self._g_vals[:k] = full[self._g_sel]
        self.G.set(self._g_vals)
        self._matrices_dirty = True
        self.g_hi[:] = rhs.reshape(-1)


class _BlockHessianQP(_MaskedRowsQP):
    """:class:`policies.qp.SparseScpQP` with dense 9x9 Hessian blocks on each stage's (x_k, u_k).

    The pattern (blocks for k < N plus the diagonal of every other unknown) is fixed at construction;
    :meth:`set_block_cost` writes the diagonal weights plus the (N, 9, 9) curvature blocks.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        n = self.N
        ks = np.arange(n)
        self._blk = np.concatenate(
            (self.ix + 6 * ks[:, None] + np.arange(6), self.iu + 3 * ks[:, None] + np.arange(3)), axis=1
        )  # (N, 9) unknowns of stage k
        rows = np.broadcast_to(self._blk[:, :, None], (n, 9, 9)).ravel()
        cols = np.broadcast_to(self._blk[:, None, :], (n, 9, 9)).ravel()
        covered = np.zeros(self.n, bool)
        covered[self._blk.ravel()] = True
        self._rest = np.flatnonzero(~covered)
        self._hpat = _Pattern(np.concatenate((rows, self._rest)), np.concatenate((cols, self._rest)),
                              (self.n, self.n))  # fmt: skip
        self.H = self._hpat.matrix
        self._hvals = np.zeros(rows.size + self._rest.size)
        self.last_y: FloatArray | None = None  # equality duals of the last solved subproblem

    def _solve_piqp(self) -> tuple[str, FloatArray, str, int]:
        out = super()._solve_piqp()
        y = np.array(self._solver.result.y, dtype=float)
        self.last_y = y if out[0] == "solved" else None
        return out

    def set_cost(self, diag_h: FloatArray, h: FloatArray) -> None:
        """Diagonal Hessian (n,) only (curvature blocks zero) and linear term (n,)."""
        self.set_block_cost(diag_h, np.zeros((self.N, 9, 9)), h)

    def set_block_cost(self, diag_h: FloatArray, blocks: FloatArray, h: FloatArray) -> None:
        """Hessian = diag(diag_h) + the stage blocks (N, 9, 9); linear term h (n,)."""
        blk = np.array(blocks, dtype=float)
        idx = np.arange(9)
        blk[:, idx, idx] += diag_h[self._blk]
        nb = blk.size
        self._hvals[:nb] = blk.ravel()
        self._hvals[nb:] = diag_h[self._rest]
        self._hpat.set(self._hvals)
        self._cost_dirty = True
        self.h[:] = h
