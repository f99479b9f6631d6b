"""SCPPlanner: the paper's accel problem (``ScpConfig.paper``) against an independent convex QP, limits,
statuses, hooks."""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import pytest

from policies.scp import PAPER_P, PAPER_Q, PAPER_R, ScpConfig, SCPPlanner, StageConstraint
from reachboom_gym.config import ACTUATOR_LIMIT_PRESETS, PAPER_REACH_GOAL, PAPER_REACH_INIT, EnvConfig
from reachboom_gym.model import (
    BoomParams,
    accel_matrices,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    rollout,
)

X0 = np.r_[inverse_kinematics(np.array(PAPER_REACH_INIT)), np.zeros(3)]
XG = np.r_[inverse_kinematics(np.array(PAPER_REACH_GOAL)), np.zeros(3)]


def independent_accel_optimum(u_max: tuple[float, float, float], n: int = 100, dt: float = 0.1) -> float:
    """The accel problem is one convex QP (linear dynamics): solve it directly with cvxpy + Clarabel."""
    params = BoomParams()
    a, b = accel_matrices(dt)
    x, u = cp.Variable((n + 1, 6)), cp.Variable((n, 3))
    p, q, r = np.array(PAPER_P), np.array(PAPER_Q), np.array(PAPER_R)
    cost = cp.sum(cp.multiply(p, cp.square(x[n] - XG)))
    cost += cp.sum(cp.multiply(np.tile(q, (n, 1)), cp.square(x[:n] - XG[None, :])))
    cost += cp.sum(cp.multiply(np.tile(r, (n, 1)), cp.square(u)))
    cons = [x[0] == X0, x[1:] == x[:-1] @ a.T + u @ b.T, cp.abs(u) <= np.array(u_max)[None, :]]
    cons += [x[:, :3] >= np.array(params.q_min)[None, :], x[:, :3] <= np.array(params.q_max)[None, :]]
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver="CLARABEL")
    assert prob.status == "optimal"
    return float(prob.value)


@pytest.mark.parametrize("solver", ["piqp", "osqp", "cvxpy"])
def test_paper_task_moderate_matches_single_qp(solver: str) -> None:
    u_max = ACTUATOR_LIMIT_PRESETS["moderate"]
    res = SCPPlanner(ScpConfig.paper(u_max=u_max, solver=solver)).plan(X0, XG)
    assert res.status == "converged", res.message
    ref = independent_accel_optimum(u_max)
    assert abs(res.cost - ref) / ref < 1e-4
    assert np.all(np.abs(res.inputs) <= np.array(u_max) + 1e-6)
    assert res.constraint_max["u_max"] <= 1e-6
    # the limits bind (the paper's moderate case saturates the shoulder for the first seconds)
    assert np.max(np.abs(res.inputs[:, :2])) > 0.99 * u_max[0]
    assert res.states.shape == (101, 6) and res.inputs.shape == (100, 3)
    assert len(res.costs) == res.iterations and res.solve_time > 0
    np.testing.assert_allclose(res.states[0], X0)
    np.testing.assert_allclose(rollout(X0, res.inputs, 0.1, BoomParams(), "accel"), res.states, atol=1e-6)


@pytest.mark.parametrize("level", ["strict", "lenient"])
def test_other_limit_levels_match_single_qp(level: str) -> None:
    u_max = ACTUATOR_LIMIT_PRESETS[level]
    res = SCPPlanner(ScpConfig.paper(u_max=u_max)).plan(X0, XG)
    assert res.status == "converged"
    assert abs(res.cost - independent_accel_optimum(u_max)) / res.cost < 1e-4
    assert np.all(np.abs(res.inputs) <= np.array(u_max) + 1e-6)


def test_adaptive_trust_region_reaches_the_same_optimum() -> None:
    base = SCPPlanner(ScpConfig.paper()).plan(X0, XG)
    assert base.status == "converged"
    assert "exact" in base.message  # the linear problem stops once the trust region is inactive (KKT)
    other = SCPPlanner(ScpConfig.paper(trust_region="adaptive")).plan(X0, XG)
    assert other.status == "converged"
    assert abs(other.cost - base.cost) / base.cost < 1e-5
    # the paper's radius-1 box really bounds each step
    fixed = SCPPlanner(ScpConfig.paper(max_iterations=1)).plan(X0, XG)
    # (centre clipped into the limits backed off by LIMIT_MARGIN: d3 = 0.05 m + 1e-6 * 0.975 m)
    assert np.max(np.abs(fixed.states - X0)) <= 1.0 + 1e-6
    # OSQP (ADMM, eps-accurate) keeps the paper's rule: one more iteration to the same optimum
    osqp = SCPPlanner(ScpConfig.paper(solver="osqp")).plan(X0, XG)
    assert osqp.iterations == base.iterations + 1 and abs(osqp.cost - base.cost) / base.cost < 1e-5


def test_osqp_plans_repeat_exactly() -> None:
    cfg = ScpConfig.paper(solver="osqp", solver_eps=1e-6)
    a = SCPPlanner(cfg).plan(X0, XG)
    b = SCPPlanner(cfg).plan(X0, XG)
    np.testing.assert_array_equal(a.inputs, b.inputs)


def test_speed_limits_bind() -> None:
    params = BoomParams(qd_max=(1.0, 1.0, 0.25))
    free = SCPPlanner(ScpConfig.paper(params=params, speed_limits=False)).plan(X0, XG)
    limited = SCPPlanner(ScpConfig.paper(params=params, speed_limits=True)).plan(X0, XG)
    assert np.max(np.abs(free.states[:, 5])) > 0.25
    assert limited.status == "converged" and "qd_max" in limited.binding
    assert np.max(np.abs(limited.states[:, 5])) <= 0.25 + 1e-6
    assert limited.constraint_max["qd_max"] <= 1e-6
    assert limited.cost > free.cost


@dataclass
class MaxHeight:
    """Nonlinear stage constraint: end-effector height z_E(q) <= z_max (m)."""

    z_max: float
    name: str = "max_height"

    def evaluate(self, xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g = forward_kinematics(xs[:, :3])[:, 2:3] - self.z_max
        gx = np.zeros((xs.shape[0], 1, 6))
        gx[:, 0, :3] = jacobian(xs[:, :3])[:, 2, :]
        return g, gx, np.zeros((xs.shape[0], 1, 3))


def test_nonlinear_stage_constraint_binds_and_changes_the_plan() -> None:
    con = MaxHeight(1.2)
    assert isinstance(con, StageConstraint)
    free = SCPPlanner(ScpConfig.paper()).plan(X0, XG)
    assert np.max(forward_kinematics(free.states[:, :3])[:, 2]) > 1.2
    res = SCPPlanner(ScpConfig.paper(constraints=(con,))).plan(X0, XG)
    # the goal (z = 1.5 m) is above the ceiling: the plan settles under it and says so
    assert res.status == "goal_not_reached", res.message
    assert "max_height" in res.binding and res.final_error > 0.2
    assert res.constraint_max["max_height"] <= 1e-5
    assert np.max(forward_kinematics(res.states[:, :3])[:, 2]) <= 1.2 + 1e-5
    assert res.cost > free.cost
    # the same constraint through the cvxpy reference gives the same plan
    ref = SCPPlanner(ScpConfig.paper(constraints=(con,), solver="cvxpy")).plan(X0, XG)
    assert ref.status == res.status and abs(ref.cost - res.cost) / res.cost < 1e-4


def test_infeasible_subproblem_is_reported() -> None:
    # boom 1 cm short of full extension, deploying at 0.6 m/s with 0.5 m/s^2: it cannot stop in range
    x0 = np.array([0.0, 0.0, 1.99, 0.0, 0.0, 0.6])
    res = SCPPlanner(ScpConfig.paper(speed_limits=False)).plan(x0, XG)  # accel: no virtual control
    assert res.status == "infeasible"
    assert not res.success and res.costs == []
    assert "infeasible" in res.message
    # with virtual control every subproblem is feasible, but the plan is honestly not converged
    soft = SCPPlanner(
        ScpConfig.paper(speed_limits=False, virtual_control_weight=10.0, max_iterations=10)
    ).plan(x0, XG)
    assert soft.status == "max_iterations"
    assert soft.virtual_control_norm > 1e-3


def test_feasible_guess_keeps_the_first_subproblem_feasible() -> None:
    # a 2 rad swing in 4 s (found by hypothesis against a joint straight-line guess, which ends 1.4 rad
    # beyond what 0.075 rad/s^2 can reach: the radius-1 box around it held no feasible plan); the
    # zero-input rollout guess is dynamically feasible, so the first subproblem always is
    x0, xg = np.array([1.0, 0.0, 1.0, 0, 0, 0]), np.array([-1.0, 0.0, 1.0, 0, 0, 0])
    planner = SCPPlanner(ScpConfig.paper(N=40))
    xs, us = planner.initial_guess(x0, xg)
    assert np.all(us == 0) and np.max(np.abs(planner.dynamics_defect(xs, us))) == 0
    ok = planner.plan(x0, xg)
    # 0.075 rad/s^2 cannot swing 2 rad in 4 s: the plan settles within the limits, honestly short
    assert ok.status == "goal_not_reached" and ok.constraint_max["u_max"] <= 0 and "u_max" in ok.binding


def test_failed_solver_is_reported() -> None:
    # one interior-point iteration cannot solve the QP: the solver reports it, the plan says failed
    from policies.scp.subproblem import QPBackend

    planner = SCPPlanner(ScpConfig.paper())
    planner._backends[0] = QPBackend(planner.problem, 0, blocks=False)
    planner._backends[0].qp.max_iter = 1
    res = planner.plan(X0, XG)
    assert res.status == "failed" and "subproblem 1" in res.message


@pytest.mark.parametrize("model", ["lagrangian", "paper"])
def test_torque_models_by_name_converge(model: str) -> None:
    params = BoomParams.with_gravity("mars")
    planner = SCPPlanner(ScpConfig(dynamics=model, params=params, u_max=params.torque_max, substeps=4))
    c = planner.config
    assert c.trust_region == "adaptive" and c.virtual_control and c.speed_limits
    res = planner.plan(X0, XG)
    assert res.status == "converged", res.message
    assert res.dynamics_defect < 1e-5
    assert res.constraint_max["u_max"] <= 1e-6 and res.constraint_max["qd_max"] <= 1e-6
    assert np.linalg.norm(forward_kinematics(res.states[-1, :3]) - np.array(PAPER_REACH_GOAL)) < 0.05


@pytest.mark.parametrize(
    "kwargs",
    [
        {"N": 0},
        {"dt": -0.1},
        {"u_max": (0.1, 0.1)},
        {"u_max": (0.1, 0.0, 0.5)},
        {"Q": (1.0,) * 5},
        {"R": (-1.0, 1.0, 1.0)},
        {"solver": "gurobi"},
        {"trust_region": "elliptic"},
        {"virtual_control_weight": -1.0},
        {"solver_eps": 0.0},
        {"stationarity_tol": np.nan},
        {"trust_radius": 0.0},
        {"dynamics": "quadrotor"},
        {"constraints": (object(),)},
        {"max_iterations": 0},
    ],
)
def test_bad_config_raises(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        ScpConfig(**kwargs)


@pytest.mark.parametrize("bad", [0.03, (0.03,), (0.03, 0.0), (np.inf, 0.05), (0.03, 0.05, 0.1)])
def test_goal_tolerance_is_a_distance_and_a_speed(bad: object) -> None:
    with pytest.raises(ValueError, match=r"goal_tolerance must be 2 finite numbers > 0 .*m/s.*got"):
        ScpConfig(goal_tolerance=bad)  # type: ignore[arg-type]
    assert ScpConfig(goal_tolerance=[0.01, 0.02]).goal_tolerance == (0.01, 0.02)
    assert ScpConfig.from_env_config(EnvConfig(goal_tolerance=0.02, speed_tolerance=0.04)).goal_tolerance == (
        0.02,
        0.04,
    )


def test_the_goal_test_reads_both_tolerances() -> None:
    """A converged plan (at the goal, at rest) fails the goal test once either tolerance is below it."""
    ok = SCPPlanner(ScpConfig.paper()).plan(X0, XG)
    assert ok.status == "converged", ok.message
    tight_speed = SCPPlanner(ScpConfig.paper(goal_tolerance=(0.03, 0.5 * ok.final_speed))).plan(X0, XG)
    assert tight_speed.status == "goal_not_reached" and "m/s (tolerance" in tight_speed.message
    tight_dist = SCPPlanner(ScpConfig.paper(goal_tolerance=(0.5 * ok.final_error, 0.05))).plan(X0, XG)
    assert tight_dist.status == "goal_not_reached"


def test_bad_plan_inputs_raise() -> None:
    planner = SCPPlanner(ScpConfig.paper(N=10))
    with pytest.raises(ValueError, match="x0"):
        planner.plan(np.zeros(5), XG)
    with pytest.raises(ValueError, match="x_goal"):
        planner.plan(X0, np.full(6, np.nan))
    with pytest.raises(ValueError, match="initial guess"):
        planner.plan(X0, XG, initial=(np.zeros((10, 6)), np.zeros((10, 3))))
    with pytest.raises(ValueError, match="unknown ScpConfig"):
        SCPPlanner(ScpConfig.paper(), horizon=3)
    with pytest.raises(ValueError, match="unknown ScpConfig"):  # a deleted option
        SCPPlanner(ScpConfig.paper(), polish=True)
    with pytest.raises(ValueError, match="max_iterations"):
        planner.plan(X0, XG, max_iterations=0)
    with pytest.raises(ValueError, match="trust_radius"):
        planner.plan(X0, XG, trust_radius=0.0)


def test_arrival_step_moves_the_terminal_weight_forward() -> None:
    free = SCPPlanner(ScpConfig.paper()).plan(X0, XG)
    early = SCPPlanner(ScpConfig.paper()).plan(X0, XG, arrival_step=70)
    ref = SCPPlanner(ScpConfig.paper(solver="cvxpy")).plan(X0, XG, arrival_step=70)
    assert early.status == ref.status == "converged"
    assert abs(early.cost - ref.cost) / ref.cost < 1e-6  # same weighted problem in the reference
    err_free = np.max(np.abs(free.states[70:] - XG))
    err_early = np.max(np.abs(early.states[70:] - XG))
    assert err_early < 1e-4 and err_free > 1e-2  # arrived and held from step 70 on
    assert early.cost > free.cost and np.all(
        np.abs(early.inputs) <= np.array(ACTUATOR_LIMIT_PRESETS["moderate"])
    )
