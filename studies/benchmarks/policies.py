"""Planner and MPC benchmarks (issue 4): the paper's reach task, accel model, moderate limits.

Every planner and policy is built the way a user is shown: ``SCPPlanner.from_env(env)`` /
``MPCPolicy.from_env(env)`` on ``gym.make("ReachBoom-v0")`` (the moderate limits are its default), the
solver chosen with ``from_env(env, solver=...)``. Rows, all measured in this one run:

* SCP plan with the default fast path (sparse QP built once, PIQP) at the exact optimum (its cost is
  compared with the one convex QP solved directly by Clarabel), target <= 10 ms median;
* the same plan with OSQP, with cvxpy compiled once (Parameters), and the paper's way, cvxpy rebuilt
  every iteration; the ratio paper-style / fast path;
* MPC (RTI, N = 100): warm step median (target <= 2 ms) and p99 (<= 5 ms) over closed-loop episodes,
  and the cold first step separately;
* for information, the ``lagrangian`` (Mars) plan of the same task on ``ReachBoomTorque-v0``'s user
  path (the torque suite's headline row, timed there against its target).
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np

from reachboom_gym.config import ACTUATOR_LIMIT_PRESETS, PAPER_REACH_GOAL, PAPER_REACH_INIT
from reachboom_gym.model import BoomParams, accel_matrices, discrete_step, inverse_kinematics
from studies.benchmarks import Row, median, percentile, row, time_call

SUITE = "policies"


def _task() -> tuple[np.ndarray, np.ndarray]:
    x0 = np.r_[inverse_kinematics(np.array(PAPER_REACH_INIT)), np.zeros(3)]
    xg = np.r_[inverse_kinematics(np.array(PAPER_REACH_GOAL)), np.zeros(3)]
    return x0, xg


def single_qp_optimum(x0: np.ndarray, xg: np.ndarray, u_max: tuple[float, float, float]) -> float:
    """The accel problem's optimum as one convex QP (no trust region), cvxpy + Clarabel."""
    import cvxpy as cp

    from policies.scp import PAPER_P, PAPER_Q, PAPER_R

    n, params = 100, BoomParams()
    a, b = accel_matrices(0.1)
    x, u = cp.Variable((n + 1, 6)), cp.Variable((n, 3))
    cost = cp.sum(cp.multiply(np.array(PAPER_P), cp.square(x[n] - xg)))
    cost += cp.sum(cp.multiply(np.tile(PAPER_Q, (n, 1)), cp.square(x[:n] - xg[None, :])))
    cost += cp.sum(cp.multiply(np.tile(PAPER_R, (n, 1)), cp.square(u)))
    cons = [x[0] == x0, x[1:] == x[:-1] @ a.T + u @ b.T, cp.abs(u) <= np.array(u_max)[None, :]]
    cons += [x[:, :3] >= np.array(params.q_min)[None, :], x[:, :3] <= np.array(params.q_max)[None, :]]
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver="CLARABEL")
    return float(prob.value)


def _accel_env() -> object:
    import gymnasium as gym

    import reachboom_gym.envs  # noqa: F401  (registers the envs)

    env = gym.make("ReachBoom-v0")  # the paper's moderate limits by default
    env.close()
    return env


def _plan_rows(budget: str) -> list[Row]:
    from policies.scp import SCPPlanner

    x0, xg = _task()
    u_max = ACTUATOR_LIMIT_PRESETS["moderate"]
    ref = single_qp_optimum(x0, xg, u_max)
    rep = 20 if budget == "small" else 200
    rows: list[Row] = []
    times: dict[str, float] = {}
    for solver, reps, target in (
        ("piqp", rep, 10e-3),
        ("osqp", max(5, rep // 10), None),
        ("cvxpy", max(3, rep // 40), None),
        ("cvxpy_rebuild", 3 if budget == "small" else 10, None),
    ):
        planner = SCPPlanner.from_env(_accel_env(), preset="paper", solver=solver)  # the paper's problem
        res = planner.plan(x0, xg)
        t = median(time_call(partial(planner.plan, x0, xg), reps, warmup=1))
        times[solver] = t
        gap = abs(res.cost - ref) / ref
        label = {
            "piqp": "SCP plan, paper task, SCPPlanner.from_env(ReachBoom-v0): sparse QP + PIQP (default)",
            "osqp": "SCP plan, same, from_env(env, solver='osqp'): OSQP (eps 1e-6, polished)",
            "cvxpy": "SCP plan, same, solver='cvxpy': compiled once (Parameters, Clarabel)",
            "cvxpy_rebuild": "SCP plan, same, solver='cvxpy_rebuild': rebuilt every iteration (paper-style)",
        }[solver]
        rows.append(
            row(
                SUITE,
                label,
                t * 1e3,
                "ms",
                "<= 10 ms" if target else "",
                (t <= target and gap < 1e-4 and res.success) if target else None,
                status=res.status,
                iterations=res.iterations,
                cost=res.cost,
                rel_gap_to_single_qp=gap,
            )
        )
    rows.append(
        row(
            SUITE,
            "SCP plan speed-up: paper-style cvxpy / sparse QP + PIQP",
            times["cvxpy_rebuild"] / times["piqp"],
            "x",
        )
    )
    gap = abs(SCPPlanner.from_env(_accel_env(), preset="paper").plan(x0, xg).cost - ref) / ref
    rows.append(
        row(SUITE, "SCP plan: relative cost gap, PIQP vs one Clarabel QP", gap, "1", "< 1e-4", gap < 1e-4)
    )
    return rows


def _mpc_rows(budget: str) -> list[Row]:
    from policies.mpc import MPCPolicy

    params = BoomParams()
    x0, xg0 = _task()
    rng = np.random.default_rng(0)
    n_random = 1 if budget == "small" else 9
    lo, hi = [-0.8, -0.8, 0.5], [0.8, 0.4, 1.7]
    goals = [xg0] + [np.r_[rng.uniform(lo, hi), np.zeros(3)] for _ in range(n_random)]
    pol = MPCPolicy.from_env(_accel_env())  # N = 100 (10 s), RTI
    t0 = time.perf_counter()
    pol.act(x0, xg0)
    first = time.perf_counter() - t0  # includes building the QP and the solver's setup
    cold: list[float] = []
    warm: list[float] = []
    warm_cpu: list[
        float
    ] = []  # process CPU time: what the step costs without the shared machine's preemption
    steps = 60 if budget == "small" else 150
    for xg in goals:
        pol.reset()
        x = x0.copy()
        for k in range(steps):
            t0, c0 = time.perf_counter(), time.process_time()
            u = pol.act(x, xg)
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            (cold if k == 0 else warm).append(dt)
            if k:
                warm_cpu.append(dc)
            x = discrete_step(x, u, 0.1, params, "accel")
    wm, wp = median(warm), percentile(warm, 99)
    cm, cp99 = median(warm_cpu), percentile(warm_cpu, 99)
    return [
        row(SUITE, "MPC warm step, MPCPolicy.from_env(ReachBoom-v0), N=100 (RTI), median", wm * 1e3, "ms",
            "<= 2 ms", wm <= 2e-3, steps=len(warm)),
        row(SUITE, "MPC warm step, same, p99", wp * 1e3, "ms", "<= 5 ms", wp <= 5e-3),
        row(SUITE, "MPC warm step, CPU time (process_time), median", cm * 1e3, "ms", "<= 2 ms", cm <= 2e-3),
        row(SUITE, "MPC warm step, CPU time (process_time), p99", cp99 * 1e3, "ms", "<= 5 ms", cp99 <= 5e-3),
        row(SUITE, "MPC cold first step, accel N=100 (full SCP), median", median(cold) * 1e3, "ms",
            episodes=len(cold)),
        row(SUITE, "MPC first step of a new policy (QP build + solver setup)", first * 1e3, "ms"),
    ]  # fmt: skip


def _torque_rows(budget: str) -> list[Row]:
    from studies.benchmarks.torque import USER_PATH, paper_task, user_planner

    planner = user_planner("mars")
    x0, xg = paper_task(planner.config.params)
    res = planner.plan(x0, xg)
    t = median(time_call(lambda: planner.plan(x0, xg), 3 if budget == "small" else 20, warmup=1))
    return [
        row(SUITE, "SCP plan, paper task, ReachBoomTorque-v0 mars user path (12 substeps), info", t * 1e3,
            "ms", status=res.status, iterations=res.iterations, path=USER_PATH),
    ]  # fmt: skip


def run(budget: str) -> list[Row]:
    """All rows of this suite (see the module docstring)."""
    return _plan_rows(budget) + _mpc_rows(budget) + _torque_rows(budget)
