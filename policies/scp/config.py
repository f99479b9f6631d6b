"""The problem and its settings: :class:`ScpConfig`, the SCvx constants, :class:`ScpResult`.

Every constant below has a one-line source; the measurements behind them are in docs/scp_design.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from reachboom_gym.config import EnvConfig
from reachboom_gym.model import BoomParams, check_model
from reachboom_gym.model.dynamics import TORQUE_MODELS

FloatArray = NDArray[np.float64]

#: The authors' weights (paper §4.2, authors' code): P = 1e3 I, Q = 2 diag(...), R = diag(...).
PAPER_P: tuple[float, ...] = (1e3,) * 6
PAPER_Q: tuple[float, ...] = (0.02, 0.02, 0.002, 0.002, 0.002, 0.0002)
PAPER_R: tuple[float, ...] = (0.1, 0.1, 0.001)

#: Solvers of the subproblem: the fast sparse-QP path and the cvxpy reference (compiled once / rebuilt).
QP_SOLVERS: tuple[str, ...] = ("piqp", "osqp")
SCP_SOLVERS: tuple[str, ...] = (*QP_SOLVERS, "cvxpy", "cvxpy_rebuild")
TRUST_REGIONS: tuple[str, ...] = ("fixed", "adaptive")
#: ``converged``: a finished plan within every limit that ends at the goal (end-effector within
#: ``goal_tolerance[0]`` of it, slower than ``goal_tolerance[1]``); ``goal_not_reached``: a settled plan
#: within the limits that ends short of the goal (``ScpResult.binding`` says which limit stops it);
#: ``infeasible``: no plan within the limits (a subproblem without solution, or a settled plan still
#: beyond a limit); ``max_iterations``; ``failed`` (solver error, trust-region collapse, closed-loop check).
STATUSES: tuple[str, ...] = ("converged", "goal_not_reached", "max_iterations", "infeasible", "failed")
#: The planner's settings presets: ``safe`` (the default: joint-speed limits, joint ranges and actuator
#: limits are constraints) and ``paper`` (the paper's §4 problem: no joint-speed limits; its plans ask the
#: boom for ~0.41 m/s, 2.4x what the XL430 deployer can). Values: the ScpConfig fields they set.
PRESETS: dict[str, dict[str, Any]] = {"safe": {}, "paper": {"speed_limits": False}}

# --- SCvx constants no caller tunes (Mao, Szmuk & Acikmese 2016 use the same roles) --------------------
TRUST_RADIUS_MIN = 1e-4  # eta_lb: the adaptive radius below which the trust region has collapsed
TRUST_RADIUS_MAX = 10.0  # eta_ub: the adaptive radius cap (SI units of states and scaled inputs)
RHO0 = 0.0  # rho_0: accept a step if actual / predicted merit decrease >= RHO0
RHO1 = 0.25  # rho_1: ... shrink the radius below RHO1
RHO2 = 0.7  # rho_2: ... grow it from RHO2 on
TRUST_SHRINK = 0.5  # beta_sh: radius factor on a poor step (ratio < RHO1)
TRUST_GROW = 2.0  # beta_gr: radius factor on a good step (ratio >= RHO2)
STEP_TOL = 1e-6  # stop when the iterate moves less than this (infinity norm), the paper's rule
# --- this planner's constants (docs/scp_design.md has the measurements) --------------------------------
VC_WEIGHT_ROLLOUT = 1e3  # lambda with feedback rollouts (iterates feasible; 10 collapsed the radius)
VC_WEIGHT_SHOOTING = 10.0  # lambda in multiple shooting (1e3 stalled the radius at 1e-2)
SLACK_WEIGHT_ROLLOUT = 10.0  # L1 weight of limit / constraint slacks with feedback rollouts
FEEDBACK_Q = (1.0,) * 6  # TV-LQR stage weights of the feedback rollouts (the cost's Q tracks too loosely)
FEEDBACK_TOL = 1e-2  # a converged plan's closed-loop rollout stays this close to it (states, SI)
ROLLOUT_MARGIN = 1e-3  # QP state limits sit this fraction of each half-range inside the true ones
MARGIN_WEIGHT = 0.1  # L1 weight of the back-off band rows (plan inside it; no violation)
LIMIT_MARGIN = 1e-6  # relative back-off of every QP bound (solver tolerance, float32 observations)
PENALTY_RAISE_MAX = 1e5  # the slack weight is raised x10 at a non-clean stationary point up to this
TAIL_AIDS_AFTER = 5  # correction QP and tube back-off act from iteration 6 (earth suite 96 -> 99 %)
BACKTRACK_HALVINGS = 1  # halvings tried along a rejected step (Nocedal & Yuan 1998)
CURVATURE_HIGH = 1.1  # a curvature-limited step with ratio above this: the model is over-curved
MODEL_SCALE_MIN = 0.5  # floor of the whole-model curvature scale (Levenberg-Marquardt style)
TUBE_BACKOFF_MAX = 0.05  # cap of the tube back-off, fraction of each half-range (1e-2: earth 97 %)
CONSTRAINT_BACKOFF_MAX = 0.05  # cap of the extra constraints' back-off, in their units
SHRINK_MIN = 0.25  # floor of the interpolated shrink factor of a rejected step (0.1: earth 98 %)


@runtime_checkable
class StageConstraint(Protocol):
    """An extra nonlinear inequality g(x_k, u_k) <= 0 on every stage k = 0..N, linearized like f_d."""

    name: str

    def evaluate(self, xs: FloatArray, us: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """xs (N+1, 6), us (N+1, 3) (last input repeated) -> g (N+1, m), dg/dx (N+1, m, 6),
        dg/du (N+1, m, 3); g <= 0 is safe."""
        ...


def _diag(name: str, v: Any, n: int) -> tuple[float, ...]:
    arr = np.asarray(v, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be {n} finite numbers >= 0 (a diagonal), got {v!r}")
    return tuple(float(a) for a in arr)


def _tolerance(v: Any) -> tuple[float, float]:
    arr = np.asarray(v, dtype=float).reshape(-1)
    if arr.shape != (2,) or not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError(
            f"goal_tolerance must be 2 finite numbers > 0 (end-effector distance m, speed m/s), got {v!r}"
        )
    return float(arr[0]), float(arr[1])


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


@dataclass(frozen=True)
class ScpConfig:
    """Settings of :class:`~policies.scp.SCPPlanner` (frozen). ``None``: the model's default, filled in
    by :meth:`resolved` (one place: :func:`model_defaults`)."""

    # the problem (paper §4): minimize J = |x_N - x_g|_P^2 + sum_k |x_k - x_g|_Q^2 + |u_k|_R^2
    dynamics: str = "accel"  # dynamics model: accel (the paper's), paper or lagrangian (torques)
    params: BoomParams = field(default_factory=BoomParams)  # joint ranges, speed limits, gravity, masses
    u_max: tuple[float, float, float] = (0.075, 0.075, 0.5)  # |u| <= u_max, rad/s^2, m/s^2 or N*m, N
    P: tuple[float, ...] = PAPER_P  # terminal state weight diagonal (6,)
    Q: tuple[float, ...] = PAPER_Q  # stage state weight diagonal (6,)
    R: tuple[float, ...] = PAPER_R  # input weight diagonal (3,)
    N: int = 100  # horizon, number of inputs
    dt: float = 0.1  # control period, s
    substeps: int = 1  # RK4 substeps per period of f_d
    speed_limits: bool = True  # |qd| <= params.qd_max (off: the paper's problem, ScpConfig.paper)
    constraints: tuple[StageConstraint, ...] = ()  # extra g(x, u) <= 0, linearized each iteration
    # SCvx (Mao, Szmuk & Acikmese 2016)
    trust_region: str | None = None  # fixed (the paper's: every step taken) or adaptive (SCvx ratio test)
    trust_radius: float = 1.0  # eta_init: infinity-norm radius on states and (scaled) inputs
    virtual_control_weight: float | None = None  # lambda of the L1 virtual control; inf: none (hard)
    virtual_control_tol: float = 1e-6  # converged only if |v|_1 + |s|_1 <= this * N
    cost_tol: float = 1e-6  # eps_abs: stop on |J_i - J_i-1| < cost_tol (adaptive: predicted too)
    stationarity_tol: float = 1e-4  # eps_rel: stop when predicted decrease < cost_tol + this * J
    max_iterations: int = 50  # iteration cap (linearizations)
    # the goal test of a settled plan (the env's success test): else status goal_not_reached
    goal_tolerance: tuple[float, float] = (0.03, 0.05)  # final end-effector distance (m), speed (m/s)
    # this planner
    feedback_rollout: bool | None = None  # every iterate a TV-LQR closed-loop rollout; torque default
    tail_aids: bool | None = None  # the SCvx tail safeguards (docs/scp_design.md); torque default
    solver: str = "piqp"  # piqp, osqp, cvxpy (reference, compiled once) or cvxpy_rebuild (paper-style)
    solver_eps: float | None = None  # QP tolerance; default 1e-9 (1e-6 for OSQP)

    def __post_init__(self) -> None:
        check_model(self.dynamics)
        for name, n in (("P", 6), ("Q", 6), ("R", 3)):
            object.__setattr__(self, name, _diag(name, getattr(self, name), n))
        um = np.asarray(self.u_max, dtype=float).reshape(-1)
        _check(um.shape == (3,) and bool(np.all(np.isfinite(um) & (um > 0))),
               f"u_max must be 3 finite numbers > 0, got {self.u_max!r}")  # fmt: skip
        object.__setattr__(self, "u_max", tuple(float(a) for a in um))
        for name in ("N", "substeps", "max_iterations"):
            v = getattr(self, name)
            _check(
                not isinstance(v, bool) and int(v) == v and v >= 1,
                f"{name} must be an integer >= 1, got {v!r}",
            )
        for name in ("dt", "trust_radius", "cost_tol", "virtual_control_tol"):
            v = getattr(self, name)
            _check(bool(np.isfinite(v) and v > 0), f"{name} must be finite and > 0, got {v!r}")
        r_lo, r_hi = TRUST_RADIUS_MIN, TRUST_RADIUS_MAX
        _check(
            r_lo <= self.trust_radius <= r_hi,
            f"trust_radius must be in [{r_lo}, {r_hi}], got {self.trust_radius}",
        )
        _check(bool(np.isfinite(self.stationarity_tol) and self.stationarity_tol >= 0),
               f"stationarity_tol must be finite and >= 0, got {self.stationarity_tol!r}")  # fmt: skip
        object.__setattr__(self, "goal_tolerance", _tolerance(self.goal_tolerance))
        w = self.virtual_control_weight
        _check(w is None or bool(w > 0), f"virtual_control_weight must be > 0 (inf: none) or None, got {w!r}")
        e = self.solver_eps
        _check(e is None or bool(np.isfinite(e) and e > 0), f"solver_eps must be finite and > 0, got {e!r}")
        tr = self.trust_region
        _check(
            tr in (None, *TRUST_REGIONS),
            f"trust_region must be one of {list(TRUST_REGIONS)} or None, got {tr!r}",
        )
        _check(self.solver in SCP_SOLVERS, f"unknown solver {self.solver!r}; accepted: {list(SCP_SOLVERS)}")
        cons = tuple(self.constraints)
        for c in cons:
            _check(isinstance(c, StageConstraint), f"constraints must follow StageConstraint, got {c!r}")
        object.__setattr__(self, "constraints", cons)

    @property
    def torque(self) -> bool:
        """Whether the inputs are torques/forces (a torque model)."""
        return self.dynamics in TORQUE_MODELS

    @property
    def virtual_control(self) -> bool:
        """Whether the dynamics rows carry virtual control (a finite ``virtual_control_weight``)."""
        return self.virtual_control_weight is not None and math.isfinite(self.virtual_control_weight)

    def resolved(self) -> ScpConfig:
        """A copy with every ``None`` replaced by :func:`model_defaults`."""
        defaults = model_defaults(self)
        return replace(self, **{k: v for k, v in defaults.items() if getattr(self, k) is None})

    @classmethod
    def paper(cls, **overrides: Any) -> ScpConfig:
        """The paper's §4 problem (preset ``paper``: no joint-speed limits), then ``overrides``."""
        return cls(**{**preset_fields("paper"), **overrides})

    @classmethod
    def from_env_config(cls, config: EnvConfig, preset: str = "safe", **overrides: Any) -> ScpConfig:
        """Settings matching an env's configuration (model, params, limits, dt, substeps, Q, R, goal
        tolerances), then the ``preset``'s fields (:data:`PRESETS`), then ``overrides`` (ScpConfig
        fields; unknown names raise ``ValueError``)."""
        check_fields(overrides)
        base: dict[str, Any] = {
            "dynamics": config.dynamics, "params": config.params, "u_max": tuple(config.u_max),
            "dt": config.dt, "substeps": config.substeps, "Q": tuple(config.Q), "R": tuple(config.R),
            "goal_tolerance": (config.goal_tolerance, config.speed_tolerance),
        }  # fmt: skip
        return cls(**{**base, **preset_fields(preset), **overrides})


def model_defaults(config: ScpConfig) -> dict[str, Any]:
    """The per-model values of the ``None`` fields: torque models run SCvx in single shooting (feedback
    rollouts) with virtual control and the tail aids; ``accel`` runs the paper's loop."""
    torque = config.torque
    fb = torque if config.feedback_rollout is None else config.feedback_rollout
    return {
        "trust_region": "adaptive" if torque else "fixed",
        "virtual_control_weight": (VC_WEIGHT_ROLLOUT if fb else VC_WEIGHT_SHOOTING) if torque else math.inf,
        "feedback_rollout": fb,
        "tail_aids": torque,
        "solver_eps": 1e-6 if config.solver == "osqp" else 1e-9,
    }


def preset_fields(preset: str) -> dict[str, Any]:
    """The ScpConfig fields of settings preset ``preset`` (:data:`PRESETS`); ``ValueError`` if unknown."""
    if preset not in PRESETS:
        raise ValueError(f"unknown planner preset {preset!r}; accepted: {sorted(PRESETS)}")
    return dict(PRESETS[preset])


def check_fields(overrides: dict[str, Any]) -> None:
    """Raise ``ValueError`` naming any key of ``overrides`` that is not an :class:`ScpConfig` field."""
    known = {f.name for f in fields(ScpConfig)}
    bad = sorted(set(overrides) - known)
    if bad:
        raise ValueError(f"unknown ScpConfig fields {bad}; accepted: {sorted(known)}")


@dataclass(frozen=True)
class ScpResult:
    """The outcome of :meth:`SCPPlanner.plan` (only status ``converged`` is a finished plan).

    Attributes:
        status: one of :data:`STATUSES`: ``converged`` (at the goal within every limit),
            ``goal_not_reached`` (settled within the limits, short of the goal), ``max_iterations``,
            ``infeasible`` (a subproblem had no solution, or the settled plan is beyond a limit) or
            ``failed`` (solver failure, trust region collapsed, or the closed-loop check failed).
        states, inputs: the plan (N+1, 6) and (N, 3) (the last accepted iterate; the guess if none).
        costs: the paper's J (with the call's stage weights) of each accepted iterate.
        iterations: SCP iterations (linearizations); ``qp_times`` has one entry per QP solved (two per
            iteration when the second-order correction runs).
        solve_time: wall time of the call, s.
        constraint_max: name -> largest value over the plan of each limit (<= 0 safe): ``u_max``,
            ``q_range``, ``qd_max`` (if on) as excesses over the limit, and each extra constraint's g.
        virtual_control_norm: |v|_1 + |s|_1 of the last subproblem (0 without virtual control).
        dynamics_defect: max |x_{k+1} - f_d(x_k, u_k)| of the plan.
        trust_radii: the radius of each iteration; next_trust_radius: the one left for a next call.
        message: why it stopped.
        final_error: end-effector distance of the plan's final state from the goal, m.
        final_speed: end-effector speed at the plan's final state, m/s.
        binding: the limits the plan is held by, by ``constraint_max`` name: those it exceeds (beyond
            1e-6 of the limit's scale) or, if none, those it rides (within 0.1 %: inputs and speeds
            anywhere on the plan, joint ranges at its final state, extra constraints within 1e-3).
        gains: the TV-LQR gains K (N, 3, 6) of the plan's closed-loop rollout (u = u_k + K_k (x - x_k)),
            None where the planner ran none (``accel``; an RTI step).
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
    final_error: float = float("nan")
    final_speed: float = float("nan")
    binding: tuple[str, ...] = ()
    gains: FloatArray | None = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        """True if the plan converged."""
        return self.status == "converged"

    @property
    def cost(self) -> float:
        """Final cost J (NaN if there is none)."""
        return self.costs[-1] if self.costs else float("nan")
