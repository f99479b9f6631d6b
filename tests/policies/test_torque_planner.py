"""SCP on the torque models: the CasADi/IPOPT oracle, the paper task's optimum, binding safety limits."""

from __future__ import annotations

import numpy as np
import pytest

from policies.constraints import BendingMomentConstraint
from tests.policies.oracles.reference_nlp import casadi_bending_moment, casadi_dynamics, solve_reference
from policies.scp import ScpConfig, SCPPlanner
from reachboom_gym.benchmarks.torque import RESIM_TOL, make_planner, paper_task, plan_case, sample_pairs
from reachboom_gym.model import BoomParams, dynamics, rollout
from reachboom_gym.model.safety import bending_moment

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
    scp = SCPPlanner(ScpConfig(dynamics="accel", params=MARS, u_max=u_max)).plan(x0, xg)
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
    """lagrangian, mars, the authors' weights, N = 100, dt = 0.1: SCP cost = IPOPT cost to 0.1 %.

    With ``polish`` (the QP's state-limit back-off released once converged, see ScpConfig); the default
    plan keeps a 1e-3 back-off on the speed limit the boom rides and costs a little more."""
    x0, xg = paper_task(MARS)
    planner = make_planner(MARS, "lagrangian", polish=True)
    res = planner.plan(x0, xg)
    assert res.status == "converged"
    default = make_planner(MARS, "lagrangian").plan(x0, xg)
    assert default.status == "converged"
    assert res.cost <= default.cost + 1e-9 <= 1.003 * res.cost
    ref = solve_reference(
        x0, xg, MARS, "lagrangian", qd_max=MARS.qd_max, bending_moment_max=MARS.bending_moment_max
    )
    assert ref.success
    assert res.cost == pytest.approx(ref.cost, rel=1e-3)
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
    # active: at the limit less the QP's back-off (rollout_margin of the limit, see ScpConfig)
    assert held.constraint_max["qd_max"] > -1.5 * ScpConfig().rollout_margin * qd_max[2]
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
    assert free.success and held.success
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
    x0, xg = sample_pairs(EARTH, 10, seed=6)[9]
    planner = make_planner(EARTH)
    planner._reset_plan_state()
    xs, us = planner.inverse_dynamics_guess(x0, xg)
    st, x1, u1, *_ = planner.solve_subproblem(x0, xg, xs, us, 0.05)
    assert st == "solved"
    d1 = planner.dynamics_defect(x1, u1)
    gap1 = np.max(np.abs(planner.feedback_rollout(x1, u1, x0, planner._last_ab)[0] - x1))
    st, x2, u2, *_ = planner.solve_subproblem(x0, xg, xs, us, 0.05, correction=-d1)
    assert st == "solved"
    gap2 = np.max(np.abs(planner.feedback_rollout(x2, u2, x0, planner._last_ab)[0] - x2))
    assert np.max(np.abs(planner.dynamics_defect(x2, u2))) < 0.3 * np.max(np.abs(d1))
    assert gap2 < 0.3 * gap1


def test_tail_aids_converge_an_earth_tail_case_within_30_iterations() -> None:
    """Suite case earth #9 (seed 6): without the tail aids the plan rides the bending-moment and speed
    limits and crawls (ratio ~0.4 at radius ~0.03, status max_iterations after 30 iterations,
    measured); with the default (tail aids on) it converges in 10 iterations to a plan that
    re-simulates within 1 cm and keeps every limit (to the planner's clean tolerance)."""
    from reachboom_gym.benchmarks.torque import MAX_ITERATIONS, NO_TAIL_AIDS

    x0, xg = sample_pairs(EARTH, 10, seed=6)[9]
    without = plan_case(make_planner(EARTH, **NO_TAIL_AIDS), x0, xg)
    assert not without["converged"] and without["status"] == "max_iterations"
    planner = make_planner(EARTH)
    rec = plan_case(planner, x0, xg)
    assert rec["converged"], rec["message"]
    assert rec["iterations"] <= MAX_ITERATIONS
    after = planner.config.tail_aids_after  # the correction QP from iteration after + 1 on
    assert rec["qp_solves"] == rec["iterations"] + max(0, rec["iterations"] - after)
    assert rec["resim_error"] <= RESIM_TOL
    # within every limit up to the planner's "clean" tolerance (violations summed <= 1e-6 N = 1e-4)
    assert max(rec["constraint_max"].values()) <= planner.config.virtual_control_tol * planner.config.N


def test_interpolated_shrink_converges_a_stalled_bending_case_sooner() -> None:
    """Suite case earth #99 (seed 6) ends pinned against the bending-moment limit at the start, where
    the moment's curvature makes every step above ~1e-3 worse. Halving the radius per rejection spends
    8 rejections and converges in 38 iterations (over the suite's 30); the interpolated shrink needs
    one rejection and 29 iterations (measured). Compared without the 30 cap, with a margin, so the
    test does not hinge on the exact count on another CPU."""
    x0, xg = sample_pairs(EARTH, 100, seed=6)[99]
    runs = {}
    for interp in (False, True):
        planner = make_planner(EARTH, max_iterations=80, shrink_interpolation=interp)
        res = planner.plan(x0, xg, initial=planner.inverse_dynamics_guess(x0, xg))
        rejected = sum(1 for t in planner.last_trace if t["ratio"] < planner.config.rho0)
        runs[interp] = (res, rejected)
    (halving, rej_h), (interp, rej_i) = runs[False], runs[True]
    assert halving.success and interp.success
    assert interp.iterations + 5 <= halving.iterations
    assert rej_i < rej_h
    assert interp.cost == pytest.approx(halving.cost, rel=1e-3)


def test_rejected_radius_follows_the_quadratic_interpolation() -> None:
    planner = make_planner(EARTH)
    c = planner.config
    assert c.shrink_interpolation
    # a* = 1 / (2 (1 - r)), clipped to [shrink_min, trust_shrink], times the step taken
    assert planner._next_radius(-1.0, 1.0, 0.8) == pytest.approx(0.25 * 0.8)
    assert planner._next_radius(-0.2, 1.0, 0.8) == pytest.approx(0.8 / (2 * 1.2))
    assert planner._next_radius(-50.0, 1.0, 0.8) == pytest.approx(c.shrink_min * 0.8)
    assert planner._next_radius(-np.inf, 1.0, 0.8) == pytest.approx(c.shrink_min * 0.8)
    halving = make_planner(EARTH, shrink_interpolation=False)
    assert halving._next_radius(-1.0, 1.0, 0.8) == pytest.approx(c.trust_shrink * 0.8)


def test_tail_aids_keep_the_paper_task_optimum_and_cost_it_no_qp() -> None:
    """The paper task converges in 4 iterations, before the correction QP and the tube start: the
    default plan solves one QP per iteration and ends at the optimum of the plan without the aids."""
    x0, xg = paper_task(MARS)
    aided = make_planner(MARS).plan(x0, xg)
    plain = make_planner(MARS, tail_aids=False).plan(x0, xg)
    assert aided.success and plain.success
    assert aided.cost == pytest.approx(plain.cost, rel=1e-3)
    assert aided.iterations <= aided_config_after(MARS)
    assert len(aided.qp_times) == aided.iterations
    assert max(aided.constraint_max.values()) <= 1e-6
    # with the two gated aids from the first iteration the same plan solves twice the QPs
    early = make_planner(MARS, tail_aids_after=0).plan(x0, xg)
    assert early.success and len(early.qp_times) >= 2 * early.iterations - 1


def aided_config_after(params: BoomParams) -> int:
    return int(make_planner(params).config.tail_aids_after)


def test_tail_aid_settings_resolve_and_validate() -> None:
    on = ScpConfig(
        dynamics="lagrangian",
        params=EARTH,
        u_max=EARTH.torque_max,
        constraints=(BendingMomentConstraint(EARTH),),
    ).resolved()  # fmt: skip  (default: on)
    assert on.second_order_correction and on.model_scaling and on.tube_backoff and on.constraint_backoff
    assert on.shrink_interpolation and on.backtracking == 1
    off = ScpConfig(dynamics="lagrangian", params=EARTH, u_max=EARTH.torque_max, tail_aids=False).resolved()
    assert not (
        off.second_order_correction
        or off.model_scaling
        or off.tube_backoff
        or off.constraint_backoff
        or off.shrink_interpolation
    )
    assert off.backtracking == 0
    one = ScpConfig(dynamics="lagrangian", params=EARTH, u_max=EARTH.torque_max, tail_aids=False,
                    backtracking=2).resolved()  # fmt: skip
    assert one.backtracking == 2 and not one.second_order_correction
    # the aids need the adaptive single-shooting loop and a fast-path solver
    for kw in ({"dynamics": "accel"}, {"solver": "cvxpy"}, {"feedback_rollout": False}):
        cfg = ScpConfig(**{"dynamics": "lagrangian", "u_max": EARTH.torque_max, "tail_aids": True, **kw})
        r = cfg.resolved()
        assert not (r.second_order_correction or r.model_scaling or r.tube_backoff or r.backtracking)
    bads: list[dict[str, float]] = [
        {"backtracking": -1},
        {"backtracking": 1.5},
        {"model_scale_min": 0.0},
        {"model_scale_min": 2.0},
        {"tube_backoff_max": -1e-3},
        {"constraint_backoff_max": np.nan},
        {"shrink_min": 0.0},
        {"shrink_min": 1.0},
        {"tail_aids_after": -1},
        {"tail_aids_after": 2.5},
    ]
    for bad in bads:
        with pytest.raises(ValueError, match=next(iter(bad))):
            ScpConfig(dynamics="lagrangian", **bad)
