"""Independent reference solve of the full nonlinear trajectory problem: CasADi + IPOPT, multiple shooting.

The test oracle for the SCP planner on the torque models. It states the paper's problem (§4) over the
full nonlinear RK4 dynamics, with no linearization and no trust region::

    minimize    (x_N - x_g)^T P (x_N - x_g) + sum_{k=0}^{N-1} (x_k - x_g)^T Q (x_k - x_g) + u_k^T R u_k
    subject to  x_0 = x_init,  x_{k+1} = RK4(x_k, u_k)  (``substeps`` steps of dt / substeps),
                |u_k| <= u_max,  q_min <= q_k <= q_max,  |qd_k| <= qd_max (optional),
                |M_root(x_k, u_k)| <= M_max (optional; at k = N with u_{N-1}),   k = 1..N for states.

Nothing here is shared with the numpy model except the parameters: the dynamics are written again in
CasADi symbols from the model's definitions -- the boom direction u(theta), V = -(m_ee d3 + lambda
d3^2 / 2) (g . u), G = dV/dq by automatic differentiation, M = diag(I_r h + a1, I_r + a2, m_t + a3) and
(``lagrangian``) the Coriolis vector from M's Christoffel symbols, c = d(M qd)/dq qd - 1/2 d(qd^T M qd)/dq;
the bending moment from u, its AD time derivatives and the rod's mass moments. IPOPT finds a local
optimum; start it near the plan being checked to compare like with like.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.model import BoomParams, check_model

FloatArray = NDArray[np.float64]

#: The authors' weights (P = 1e3 I, Q = 2 diag(...), R = diag(...)).
PAPER_P = tuple([1.0e3] * 6)
PAPER_Q = (0.02, 0.02, 0.002, 0.002, 0.002, 0.0002)
PAPER_R = (0.1, 0.1, 0.001)


@dataclass(frozen=True)
class ReferenceResult:
    """Outcome of :func:`solve_reference`.

    Attributes:
        status: IPOPT's return status (``Solve_Succeeded`` on success).
        success: IPOPT reported a (locally) optimal, feasible point.
        states: (N + 1, 6) [rad, rad, m, rad/s, rad/s, m/s]; inputs: (N, 3) in the model's units.
        cost: the paper's J at the solution.
        iterations: IPOPT iterations; solve_time: wall time of the solve, s.
        constraint_max: largest value per safety constraint (<= 0 safe): ``bending_moment`` (N*m).
    """

    status: str
    success: bool
    states: FloatArray
    inputs: FloatArray
    cost: float
    iterations: int
    solve_time: float
    constraint_max: dict[str, float] = field(default_factory=dict)


def _direction(ca: Any, t1: Any, t2: Any) -> Any:
    c1, s1, c2, s2 = ca.cos(t1), ca.sin(t1), ca.cos(t2), ca.sin(t2)
    return ca.vertcat(
        0.5 * (s2 * (c1 + 1) - c2 * (c1 - 1)),
        -s1 * (c2 - s2) / np.sqrt(2.0),
        0.5 * (c2 * (c1 + 1) - s2 * (c1 - 1)),
    )


def casadi_dynamics(params: BoomParams, model: str) -> Any:
    """CasADi Function f(x (6), u (3)) -> x_dot (6), written independently of the numpy model."""
    import casadi as ca

    check_model(model)
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 3)
    q, qd = x[:3], x[3:]
    if model == "accel":
        return ca.Function("f", [x, u], [ca.vertcat(qd, u)])
    lam, mee = params.boom_density, params.ee_mass
    g = ca.DM(params.gravity_vector)
    d3 = q[2]
    ud = _direction(ca, q[0], q[1])
    pot = -(mee * d3 + 0.5 * lam * d3**2) * ca.dot(g, ud)
    grav = ca.gradient(pot, q)
    if model == "lagrangian":
        ir = mee * d3**2 + lam * d3**3 / 3
    else:
        ir = (2 * mee + 4 * lam * d3 / 3) * d3**2
    h = ca.sin(q[1] - np.pi / 4) ** 2
    a = params.armature
    mdiag = ca.vertcat(ir * h + a[0], ir + a[1], mee + lam * d3 + a[2])
    rhs = u - grav
    if model == "lagrangian":
        mqd = mdiag * qd
        cor = ca.jtimes(mqd, q, qd) - 0.5 * ca.gradient(ca.dot(qd, mqd), q)
        rhs = rhs - cor
    return ca.Function("f", [x, u], [ca.vertcat(qd, rhs / mdiag)])


def casadi_bending_moment(params: BoomParams, f: Any) -> Any:
    """CasADi Function (x (6), u (3)) -> |M_root| (N*m) with qdd from the dynamics Function f."""
    import casadi as ca

    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 3)
    qdd = f(x, u)[3:]
    th, thd, thdd = x[:2], x[3:5], qdd[:2]
    d3, d3d = x[2], x[5]
    ud = _direction(ca, th[0], th[1])
    udot = ca.jtimes(ud, th, thd)
    uddot = ca.jtimes(udot, ca.vertcat(th, thd), ca.vertcat(thd, thdd))
    lam, mee = params.boom_density, params.ee_mass
    s1 = mee * d3 + lam * d3**2 / 2
    s2 = mee * d3**2 + lam * d3**3 / 3
    load = s1 * (2 * d3d * udot - ca.DM(params.gravity_vector)) + s2 * uddot
    mvec = ca.cross(ud, load)
    return ca.Function("bend", [x, u], [ca.sqrt(ca.dot(mvec, mvec) + 1e-12)])


def _rk4(f: Any, dt: float, substeps: int) -> Any:
    import casadi as ca

    x, u = ca.SX.sym("x", 6), ca.SX.sym("u", 3)
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk, u)
        k2 = f(xk + 0.5 * h * k1, u)
        k3 = f(xk + 0.5 * h * k2, u)
        k4 = f(xk + h * k3, u)
        xk = xk + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("fd", [x, u], [xk])


def _vec(name: str, v: ArrayLike | None, n: int, default: tuple[float, ...]) -> FloatArray:
    arr = np.asarray(default if v is None else v, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {n} finite numbers (a diagonal), got {v!r}")
    return arr


def paper_cost(
    states: ArrayLike, inputs: ArrayLike, x_goal: ArrayLike, P: ArrayLike, Q: ArrayLike, R: ArrayLike
) -> float:
    """The paper's J for states (N+1, 6), inputs (N, 3) and diagonal weights P (6,), Q (6,), R (3,)."""
    xs, us, xg = np.asarray(states), np.asarray(inputs), np.asarray(x_goal)
    e = xs - xg
    return float(
        e[-1] @ (np.asarray(P) * e[-1]) + np.sum(np.asarray(Q) * e[:-1] ** 2) + np.sum(np.asarray(R) * us**2)
    )


def solve_reference(
    x0: ArrayLike,
    x_goal: ArrayLike,
    params: BoomParams,
    model: str = "lagrangian",
    *,
    N: int = 100,
    dt: float = 0.1,
    substeps: int = 1,
    u_max: ArrayLike | None = None,
    P: ArrayLike | None = None,
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    qd_max: ArrayLike | None = None,
    state_bounds: bool = True,
    bending_moment_max: float | None = None,
    guess_states: ArrayLike | None = None,
    guess_inputs: ArrayLike | None = None,
    tol: float = 1e-10,
    max_iter: int = 3000,
) -> ReferenceResult:
    """Solve the nonlinear trajectory problem with IPOPT (multiple shooting).

    Args:
        x0, x_goal: start and goal states (6,) [rad, rad, m, rad/s, rad/s, m/s].
        params: boom parameters (gravity, masses, joint ranges ``q_min``/``q_max``).
        model: dynamics model name.
        N, dt, substeps: horizon steps, control period (s) and RK4 substeps per period.
        u_max: input limits (3,); default ``params.torque_max`` (N*m, N*m, N) for torque models.
        P, Q, R: diagonals of the weights (6,), (6,), (3,); default the authors'.
        qd_max: joint-speed limits (3,) (rad/s, rad/s, m/s) on x_1..x_N, or ``None`` for none.
        state_bounds: keep q_1..q_N within the joint ranges.
        bending_moment_max: buckling moment (N*m) for |M_root| <= M_max, or ``None`` for none.
        guess_states, guess_inputs: initial guess (N+1, 6), (N, 3); default: x0 held, with the
            gravity-compensating input of x0 (zero for ``accel``).
        tol, max_iter: IPOPT tolerance and iteration cap.

    Returns:
        A :class:`ReferenceResult`; ``success`` is False (never a silent plan) if IPOPT failed.
    """
    import casadi as ca

    check_model(model)
    x0 = _vec("x0", x0, 6, ())
    xg = _vec("x_goal", x_goal, 6, ())
    if int(N) != N or N < 1:
        raise ValueError(f"N must be an integer >= 1, got {N!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    umax = _vec("u_max", u_max, 3, tuple(params.torque_max) if model != "accel" else (np.inf,) * 3)
    p_w, q_w, r_w = _vec("P", P, 6, PAPER_P), _vec("Q", Q, 6, PAPER_Q), _vec("R", R, 3, PAPER_R)

    f = casadi_dynamics(params, model)
    fd = _rk4(f, dt, substeps)
    opti = ca.Opti()
    X = opti.variable(6, N + 1)
    U = opti.variable(3, N)
    opti.subject_to(X[:, 0] == x0)
    opti.subject_to(fd.map(N)(X[:, :N], U) == X[:, 1:])
    for i in range(3):
        if np.isfinite(umax[i]):
            opti.subject_to(opti.bounded(-umax[i], U[i, :], umax[i]))
        if state_bounds:
            opti.subject_to(opti.bounded(params.q_min[i], X[i, 1:], params.q_max[i]))
    if qd_max is not None:
        vmax = _vec("qd_max", qd_max, 3, ())
        for i in range(3):
            opti.subject_to(opti.bounded(-vmax[i], X[3 + i, 1:], vmax[i]))
    bend = None
    if bending_moment_max is not None:
        bend = casadi_bending_moment(params, f)
        ucat = ca.horzcat(U, U[:, N - 1])
        opti.subject_to(bend.map(N + 1)(X, ucat) <= float(bending_moment_max))
    E = X - ca.repmat(ca.DM(xg), 1, N + 1)
    cost = ca.sum1(ca.DM(p_w) * E[:, N] ** 2)
    cost += ca.sum2(ca.sum1(ca.repmat(ca.DM(q_w), 1, N) * E[:, :N] ** 2))
    cost += ca.sum2(ca.sum1(ca.repmat(ca.DM(r_w), 1, N) * U**2))
    opti.minimize(cost)

    if guess_states is None:
        guess_states = np.tile(x0, (N + 1, 1))
    if guess_inputs is None:
        hold = np.zeros(3) if model == "accel" else np.asarray(f(np.r_[x0[:3], 0, 0, 0], np.zeros(3)))[3:, 0]
        m_hold = np.zeros(3)
        if model != "accel":  # u = -M qdd(u=0) = G(q) at rest
            ones = np.asarray(f(np.r_[x0[:3], 0, 0, 0], np.ones(3)))[3:, 0] - hold
            m_hold = -hold / ones
        guess_inputs = np.tile(np.clip(m_hold, -umax, umax), (N, 1))
    opti.set_initial(X, np.asarray(guess_states, dtype=float).T)
    opti.set_initial(U, np.asarray(guess_inputs, dtype=float).T)
    opti.solver(
        "ipopt",
        {"print_time": False},
        {"print_level": 0, "tol": tol, "max_iter": max_iter, "sb": "yes", "acceptable_iter": 0},
    )
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        getter: Any = sol.value
        stats = sol.stats()
    except RuntimeError:
        getter = opti.debug.value
        stats = opti.stats()
    elapsed = time.perf_counter() - t0
    xs = np.asarray(getter(X), dtype=float).T.reshape(N + 1, 6)
    us = np.asarray(getter(U), dtype=float).T.reshape(N, 3)
    status = str(stats.get("return_status", "unknown"))
    cons: dict[str, float] = {}
    if bend is not None:
        vals = np.asarray(bend.map(N + 1)(xs.T, np.hstack((us.T, us[-1:].T))), dtype=float)
        cons["bending_moment"] = float(vals.max() - float(bending_moment_max))  # type: ignore[arg-type]
    return ReferenceResult(
        status=status,
        success=bool(stats.get("success", False)),
        states=xs,
        inputs=us,
        cost=paper_cost(xs, us, xg, p_w, q_w, r_w),
        iterations=int(stats.get("iter_count", -1)),
        solve_time=elapsed,
        constraint_max=cons,
    )
