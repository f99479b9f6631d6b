"""SCP on the torque models: the CasADi/IPOPT oracle, the paper task's optimum, binding safety limits."""

from __future__ import annotations

import numpy as np
import pytest

from policies.constraints import BendingMomentConstraint
from policies.scp import ScpConfig, SCPPlanner, model_defaults
from policies.scp.config import ROLLOUT_MARGIN, SHRINK_MIN, TAIL_AIDS_AFTER, TRUST_SHRINK
from reachboom_gym.model import BoomParams, dynamics, rollout
from reachboom_gym.model.safety import bending_moment
from studies.benchmarks.torque import RESIM_TOL, make_planner, paper_task, plan_case, sample_pairs
from tests.policies.oracles.reference_nlp import casadi_bending_moment, casadi_dynamics, solve_reference

MARS = BoomParams.with_gravity("mars")


@pytest.mark.parametrize("model", ["lagrangian", "paper", "accel"])
def test_casadi_model_is_the_numpy_model(model: str) -> None:
    rng = np.random.default_rng(0)
    f = casadi_dynamics(MARS, model)
    bend = casadi_bending_moment(MARS, f)
    for _ in range(5):
        x = np.r_[rng.uniform(-2, 2), rng.uniform(-1.4, 1.4), rng.uniform(0.1, 2.0), rng.normal(size=3)]
        u = rng.normal(size=3)
        np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), dynamics(x, u, MARS, model), atol=1e-10)
        assert float(bend(x, u)) == pytest.approx(float(bending_moment(x, u, MARS, model)), abs=1e-8)


def test_reference_accel_matches_the_scp_qp_optimum() -> None:
    """For accel the problem is one convex QP: IPOPT and the SCP (exact on linear dynamics) agree."""
    x0, xg = paper_task(MARS)
    u_max = (0.075, 0.075, 0.5)
    ref = solve_reference(x0, xg, MARS, "accel", u_max=u_max)
    scp = SCPPlanner(ScpConfig.paper(dynamics="accel", params=MARS, u_max=u_max)).plan(x0, xg)
    assert ref.success and scp.success
    assert ref.cost == pytest.approx(scp.cost, rel=1e-5)


def test_reference_is_feasible_and_independent_of_its_guess() -> None:
    x0, xg = paper_task(MARS)
    a = solve_reference(x0, xg, MARS, "lagrangian", qd_max=MARS.qd_max)
    guess_x = np.linspace(x0, xg, 101)
    b = solve_reference(x0, xg, MARS, "lagrangian", qd_max=MARS.qd_max, guess_states=guess_x)
    assert a.success and b.success
    assert a.cost == pytest.approx(b.cost, rel=1e-6)
    steps = np.array(
        [rollout(a.states[k], a.inputs[k : k + 1], 0.1, MARS, "lagrangian")[-1] for k in range(100)]
    )
    assert np.max(np.abs(steps - a.states[1:])) < 1e-8
    assert np.all(np.abs(a.inputs) <= np.asarray(MARS.torque_max) + 1e-8)
    assert np.all(np.abs(a.states[:, 3:]) <= np.asarray(MARS.qd_max) + 1e-8)


def test_paper_task_matches_ipopt_local_optimum() -> None:
    """lagrangian, mars, the authors' weights, N = 100, dt = 0.1: SCP cost = IPOPT cost to 0.2 %.

    The plan is the optimum of the problem with the QP's state limits backed off by ROLLOUT_MARGIN of
    each half-range (so rollouts stay inside the true ones): the boom rides its speed limit, and the
    back-off costs it 0.14 % against IPOPT at the true limit."""
    x0, xg = paper_task(MARS)
    res = make_planner(MARS, "lagrangian").plan(x0, xg)
    assert res.status == "converged"
    ref = solve_reference(
        x0, xg, MARS, "lagrangian", qd_max=MARS.qd_max, bending_moment_max=MARS.bending_moment_max
    )
    assert ref.success
    assert ref.cost <= res.cost <= 1.002 * ref.cost
    resim = rollout(x0, res.inputs, 0.1, MARS, "lagrangian")
    assert np.max(np.abs(resim - res.states)) <= RESIM_TOL
    assert max(v for v in res.constraint_max.values()) <= 1e-6


def test_speed_limit_binds_and_changes_the_plan() -> None:
    x0, xg = paper_task(MARS)
    free = make_planner(MARS, speed_limits=False).plan(x0, xg)
    held = make_planner(MARS, speed_limits=True).plan(x0, xg)
    assert free.success and held.success
    qd_max = np.asarray(MARS.qd_max)
    assert np.max(np.abs(free.states[:, 5])) > 1.2 * qd_max[2]  # the boom would deploy faster ...
    assert np.max(np.abs(held.states[:, 3:]) - qd_max) <= 1e-6  # ... but is held at its motor's speed
    # active: at the limit less the QP's back-off (ROLLOUT_MARGIN of the limit)
    assert held.constraint_max["qd_max"] > -1.5 * ROLLOUT_MARGIN * qd_max[2]
    assert held.cost > free.cost


def test_bending_moment_binds_and_changes_the_plan() -> None:
    x0, xg = paper_task(MARS)
    free = make_planner(MARS, constraints=()).plan(x0, xg)
    peak = float(np.max(bending_moment(np.vstack(free.states[:-1]), free.inputs, MARS)))
    limit = 0.85 * peak
    held = make_planner(MARS, constraints=(BendingMomentConstraint(MARS, moment_max=limit),)).plan(x0, xg)
    assert held.success, held.message
    assert held.constraint_max["bending_moment"] <= 1e-4  # N*m; the closed-loop rollout may add ~1e-5
    assert held.constraint_max["bending_moment"] > -1e-3  # active
    assert held.cost > free.cost


def test_joint_range_binds_and_changes_the_plan() -> None:
    x0, xg = paper_task(MARS)  # goal boom length 1.66 m
    short = MARS.replace(q_max=(np.pi, np.pi / 2, 1.5))
    free = make_planner(MARS).plan(x0, xg)
    held = make_planner(short, constraints=(BendingMomentConstraint(short),)).plan(x0, xg)
    # the goal is beyond the shorter range: the plan settles at its end and says so
    assert free.success and held.status == "goal_not_reached", held.message
    assert "q_range" in held.binding and "outside the joint range" in held.message
    assert np.max(free.states[:, 2]) > 1.6
    assert np.max(held.states[:, 2]) <= 1.5 + 1e-6
    assert held.constraint_max["q_range"] > -1e-4


@pytest.mark.slow
@pytest.mark.parametrize("aids", [False, True], ids=["no_tail_aids", "tail_aids"])
@pytest.mark.parametrize("gravity", ["earth", "mars", "moon", "zero"])
def test_convergence_slice_is_dynamically_feasible(gravity: str, aids: bool) -> None:
    """Seeded slice of the suite: every converged plan re-simulates within 1 cm (see docs/results)."""
    import os

    n = 2 if os.environ.get("REACHBOOM_BUDGET", "full") == "small" else 10
    params = BoomParams.with_gravity(gravity)
    planner = make_planner(params, tail_aids=aids)
    recs = [plan_case(planner, x0, xg) for x0, xg in sample_pairs(params, n, seed=6)]
    for r in recs:
        if r["status"] == "converged":
            assert r["resim_error"] <= RESIM_TOL
            assert r["constraint_max"]["u_max"] <= 1e-9
    assert sum(r["converged"] for r in recs) >= n // 2


EARTH = BoomParams.with_gravity("earth")


def test_second_order_correction_puts_the_qp_plan_on_the_nonlinear_dynamics() -> None:
    """The correction subproblem (same linearization, affine term + the first solution's defect) has a
    much smaller one-step defect and closed-loop rollout gap than the first solution (second order)."""
    from dataclasses import replace

    x0, xg = sample_pairs(EARTH, 10, seed=6)[9]
    planner = make_planner(EARTH)
    st = planner._start(x0, xg, None, None, 0.05, None, fresh=True)
    sub = planner.subproblem(st)
    first = planner.solve_subproblem(sub)
    assert first.status == "solved"
    d1 = planner.dynamics_defect(first.xs, first.us)
    second = planner.solve_subproblem(replace(sub, c=sub.c - d1))
    assert second.status == "solved"
    gap1, gap2 = (
        np.max(np.abs(planner.feedback_rollout(s.xs, s.us, x0, (sub.a, sub.b))[0] - s.xs))
        for s in (first, second)
    )
    assert np.max(np.abs(planner.dynamics_defect(second.xs, second.us))) < 0.3 * np.max(np.abs(d1))
    assert gap2 < 0.3 * gap1


def test_tail_aids_converge_an_earth_tail_case_within_30_iterations() -> None:
    """Suite case earth #9 (seed 6): without the tail aids the plan rides the bending-moment and speed
    limits and crawls (ratio ~0.4 at radius ~0.03, status max_iterations after 30 iterations,
    measured); with the default (tail aids on) it converges in 10 iterations to a plan that
    re-simulates within 1 cm and keeps every limit (to the planner's clean tolerance)."""
    from studies.benchmarks.torque import MAX_ITERATIONS, NO_TAIL_AIDS

    x0, xg = sample_pairs(EARTH, 10, seed=6)[9]
    without = plan_case(make_planner(EARTH, **NO_TAIL_AIDS), x0, xg)
    assert not without["converged"] and without["status"] == "max_iterations"
    planner = make_planner(EARTH)
    rec = plan_case(planner, x0, xg)
    assert rec["converged"], rec["message"]
    assert rec["iterations"] <= MAX_ITERATIONS
    # the correction QP from iteration TAIL_AIDS_AFTER + 1 on
    assert rec["qp_solves"] == rec["iterations"] + max(0, rec["iterations"] - TAIL_AIDS_AFTER)
    assert rec["resim_error"] <= RESIM_TOL
    # within every limit up to the planner's "clean" tolerance (violations summed <= 1e-6 N = 1e-4)
    assert max(rec["constraint_max"].values()) <= planner.config.virtual_control_tol * planner.config.N


def test_rejected_radius_follows_the_quadratic_interpolation() -> None:
    """A rejected step's radius is a* = 1 / (2 (1 - r)) times the step taken, clipped to [SHRINK_MIN,
    TRUST_SHRINK] (a tail aid: earth suite case #99 converges in 29 iterations instead of 38)."""
    x0, xg = paper_task(EARTH)
    planner = make_planner(EARTH)
    st = planner._start(x0, xg, None, None, 1.0, None, fresh=True)
    assert planner._next_radius(st, -1.0, 0.8) == pytest.approx(0.25 * 0.8)
    assert planner._next_radius(st, -0.2, 0.8) == pytest.approx(0.8 / (2 * 1.2))
    assert planner._next_radius(st, -50.0, 0.8) == pytest.approx(SHRINK_MIN * 0.8)
    assert planner._next_radius(st, -np.inf, 0.8) == pytest.approx(SHRINK_MIN * 0.8)
    halving = make_planner(EARTH, tail_aids=False)
    assert halving._next_radius(st, -1.0, 0.8) == pytest.approx(TRUST_SHRINK * 0.8)


def test_tail_aids_keep_the_paper_task_optimum_and_cost_it_no_qp() -> None:
    """The paper task converges in 4 iterations, before the correction QP and the tube start: the
    default plan solves one QP per iteration and ends at the optimum of the plan without the aids."""
    x0, xg = paper_task(MARS)
    aided = make_planner(MARS).plan(x0, xg)
    plain = make_planner(MARS, tail_aids=False).plan(x0, xg)
    assert aided.success and plain.success
    assert aided.cost == pytest.approx(plain.cost, rel=1e-3)
    assert aided.iterations <= TAIL_AIDS_AFTER
    assert len(aided.qp_times) == aided.iterations
    assert max(aided.constraint_max.values()) <= 1e-6


def test_model_defaults_and_where_the_tail_aids_act() -> None:
    torque = ScpConfig(dynamics="lagrangian", params=EARTH, u_max=EARTH.torque_max)
    assert model_defaults(torque) == {
        "trust_region": "adaptive", "virtual_control_weight": 1e3,
        "feedback_rollout": True, "tail_aids": True, "solver_eps": 1e-9,
    }  # fmt: skip
    shooting = model_defaults(ScpConfig(dynamics="lagrangian", feedback_rollout=False))
    assert shooting["virtual_control_weight"] == 10.0 and shooting["feedback_rollout"] is False
    accel = ScpConfig().resolved()
    assert accel.trust_region == "fixed" and not accel.virtual_control and accel.speed_limits
    assert torque.speed_limits and not ScpConfig.paper().speed_limits
    assert not accel.tail_aids and accel.resolved() == accel
    assert SCPPlanner(torque)._aids and not SCPPlanner(torque, tail_aids=False)._aids
    # the aids need the adaptive single-shooting loop
    for kw in ({"dynamics": "accel"}, {"feedback_rollout": False}, {"trust_region": "fixed"}):
        assert not SCPPlanner(torque, tail_aids=True, **kw)._aids
    assert SCPPlanner(torque, solver="cvxpy")._aids  # the reference runs the same algorithm
    for gone in (
        "polish",
        "tail_aids_after",
        "shrink_interpolation",
        "feedback_q",
        "initial_guess",
        "rho0",
        "speed_tolerance",
    ):
        with pytest.raises(ValueError, match="unknown ScpConfig"):
            SCPPlanner(torque, **{gone: None})
