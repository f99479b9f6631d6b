"""The fast sparse-QP path against the cvxpy reference, subproblem by subproblem and plan by plan."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from policies.scp import ScpConfig, SCPPlanner
from policies.scp.cvxpy_ref import CvxpyBackend
from policies.scp.subproblem import model_value
from reachboom_gym.model import BoomParams, forward_kinematics, jacobian
from tests.policies.test_scp import X0, XG, MaxHeight

MARS = BoomParams.with_gravity("mars")


def _perturbed_state(planner: SCPPlanner, seed: int, scale: float):  # type: ignore[no-untyped-def]
    """A plan state about a perturbed, dynamically feasible iterate (inputs scale * u_max off the guess)."""
    xs, us = planner.initial_guess(X0, XG)
    us = us + scale * np.random.default_rng(seed).uniform(-1, 1, us.shape) * np.asarray(planner.config.u_max)
    us = np.clip(us, -planner.problem.u_bound, planner.problem.u_bound)
    return planner._start(X0, XG, (planner.problem.rollout(X0, us), us), None, None, None, fresh=True)


@pytest.mark.parametrize("model", ["accel", "lagrangian", "paper"])
@pytest.mark.parametrize("solver", ["piqp", "osqp"])
def test_fast_subproblem_equals_cvxpy_reference(model: str, solver: str) -> None:
    """Every term of the subproblem the fast path solves (torque defaults: soft limits with back-off
    band rows, second-order blocks from the first solve's duals, a scaled model) has the same optimum
    in the cvxpy statement. OSQP runs multiple shooting (hard limits, lambda 10): ADMM does not reach
    its tolerance on this far-infeasible iterate's soft rows."""
    u_max = (0.075, 0.075, 0.5) if model == "accel" else MARS.torque_max
    kw = dict(
        dynamics=model, params=MARS, u_max=u_max, speed_limits=True, constraints=(MaxHeight(1.0),), N=30
    )
    if model == "accel" or solver == "osqp":
        kw.update(virtual_control_weight=10.0, feedback_rollout=False)
    fast = SCPPlanner(ScpConfig(solver=solver, **kw))  # type: ignore[arg-type]
    st = _perturbed_state(fast, 0, 0.3)
    half = 0.5 if solver == "piqp" else 1.0  # a scaled model (a tail aid: single shooting, PIQP only)
    for radius, backoff, scale in ((1.0, None, 1.0), (0.05, 0.01, half)):
        st.radius, st.model_scale = radius, scale
        if backoff is not None and st.g_backoff is not None:
            st.g_backoff = np.full_like(st.g_backoff, backoff)
        sub = fast.subproblem(st)
        ref = CvxpyBackend(fast.problem, sub.gx.shape[1], rebuild=False, blocks=sub.blocks is not None)
        sf, sr = fast.solve_subproblem(sub), ref.solve(sub)
        assert sf.status == sr.status == "solved"
        (lf, vf), (lr, vr) = model_value(fast.problem, sub, sf), model_value(fast.problem, sub, sr)
        assert abs(lf - lr) <= 1e-5 * max(1.0, abs(lr))
        assert abs(vf - vr) <= 1e-4 * max(1.0, vr)  # the same violation |v|_1 + |s|_1
        # the optimal value is sharp; the minimizer is flat along weakly penalized directions
        assert np.max(np.abs(sf.xs - sr.xs)) <= 3e-2 * (np.max(np.abs(sr.xs)) + 1.0)
        tol = 1e-4 if solver == "osqp" else 1e-7  # OSQP (ADMM) meets bounds only to ~eps * scale
        assert np.all(np.abs(sf.us) <= np.array(u_max) + tol)
        ru = radius * fast.problem.input_scale(st.xs)  # torque models: M_ii(q) / dt per input
        centre_u = st.us if fast.problem.soft_limits else np.clip(st.us, -np.array(u_max), u_max)
        assert np.all(np.abs(sf.us - centre_u) <= ru + tol)
        centre = st.xs if fast.problem.soft_limits else np.clip(st.xs, *st.limits)
        assert np.max(np.abs(sf.xs - centre)[1:] - radius) <= tol
        qp = fast._backends[sub.gx.shape[1]].qp  # the fast QP's solution satisfies its equality rows
        z = fast._backends[sub.gx.shape[1]].last_z
        assert np.max(np.abs(qp.A_eq.matrix @ z - qp.b_eq)) <= 1e-5 * max(1.0, np.max(np.abs(qp.b_eq)))
        if solver == "piqp":  # the multipliers the next second-order term uses agree too (up to the
            # few a degenerate optimum leaves free)
            assert sf.duals is not None and sr.duals is not None
            err = np.abs(sf.duals - sr.duals) / max(1.0, float(np.max(np.abs(sr.duals))))
            assert np.quantile(err, 0.95) <= 1e-3 and np.max(err) <= 0.05
        st.duals = sf.duals
    if model != "accel" and solver == "piqp":
        assert sub.blocks is not None and np.max(np.abs(sub.blocks)) > 0  # the blocks were exercised


def test_cvxpy_planner_runs_the_fast_path_algorithm() -> None:
    """The whole default torque algorithm through the cvxpy reference (single shooting, second-order
    term, the bending moment with its back-off rows, correction QPs from iteration 6): the same
    iterations, QP count, ratios and cost as PIQP on an earth suite case (N = 30 at 0.2 s)."""
    from studies.benchmarks.torque import default_constraints, sample_pairs

    earth = BoomParams.with_gravity("earth")
    x0, xg = sample_pairs(earth, 2, seed=6)[1]
    kw = dict(dynamics="lagrangian", params=earth, u_max=earth.torque_max, N=30, dt=0.2, cost_tol=1e-4,
              max_iterations=30, constraints=default_constraints(earth, "lagrangian"))  # fmt: skip
    fast, slow = SCPPlanner(ScpConfig(**kw)), SCPPlanner(ScpConfig(solver="cvxpy", **kw))  # type: ignore[arg-type]
    a, b = fast.plan(x0, xg), slow.plan(x0, xg)
    assert a.status == b.status == "converged"
    assert a.iterations == b.iterations > 6 and len(a.qp_times) == len(b.qp_times) > a.iterations
    np.testing.assert_allclose(
        [t["ratio"] for t in slow.last_trace], [t["ratio"] for t in fast.last_trace], atol=1e-3
    )
    assert b.cost == pytest.approx(a.cost, rel=1e-5)


def test_qp_is_built_once_and_updated_in_place() -> None:
    planner = SCPPlanner(ScpConfig(dynamics="lagrangian", params=MARS, u_max=MARS.torque_max, N=20))
    planner.plan(X0, XG)
    (backend,) = planner._backends.values()
    data = backend.qp.A_eq.matrix.data.copy()
    planner.plan(X0, XG + np.r_[0.1, 0.0, -0.2, 0, 0, 0])
    assert list(planner._backends.values()) == [backend]  # same object, same pattern
    assert backend.qp.A_eq.matrix.data.shape == data.shape
    assert not np.array_equal(backend.qp.A_eq.matrix.data, data)  # new linearization written in place


def test_constraint_jacobian_of_test_helper_is_consistent() -> None:
    # guard for the helper used above: dg/dq equals the FK Jacobian's z row
    q = np.array([[0.3, -0.2, 1.1]])
    xs = np.c_[q, np.zeros((1, 3))]
    g, gx, _ = MaxHeight(1.0).evaluate(xs, np.zeros((1, 3)))
    assert g[0, 0] == pytest.approx(forward_kinematics(q)[0, 2] - 1.0)
    np.testing.assert_allclose(gx[0, 0, :3], jacobian(q)[0, 2])


def test_reused_scaling_gives_the_solutions_of_fresh_solvers() -> None:
    """PIQP's data scaling is recomputed only every RESCALE_INTERVAL updates: each updated solve has the
    optimal value of a solver set up (and scaled) afresh on the same QP data."""
    import piqp

    from policies.scp.qp import RESCALE_INTERVAL

    planner = SCPPlanner(ScpConfig(dynamics="lagrangian", params=MARS, u_max=MARS.torque_max, N=20))
    for k in range(RESCALE_INTERVAL + 3):
        st = _perturbed_state(planner, 2 + k, 0.2)
        st.radius = 0.1
        sol = planner.solve_subproblem(planner.subproblem(st))
        assert sol.status == "solved", k
        (backend,) = planner._backends.values()
        qp = backend.qp
        fresh = piqp.SparseSolver()
        for name in ("eps_abs", "eps_rel", "eps_duality_gap_abs", "eps_duality_gap_rel"):
            setattr(fresh.settings, name, qp.eps)
        fresh.settings.verbose = False
        g_lo = np.full(qp.g_hi.size, -np.inf)
        fresh.setup(qp.H, qp.h, qp.A_eq.matrix, qp.b_eq, qp.G.matrix, g_lo, qp.g_hi, qp.lo, qp.hi)
        assert fresh.solve() == piqp.PIQP_SOLVED
        z, zf = backend.last_z, np.array(fresh.result.x)
        obj, obj_f = (0.5 * v @ (qp.H @ v) + qp.h @ v for v in (z, zf))
        assert abs(obj - obj_f) <= 1e-6 * max(1.0, abs(obj_f)), (k, obj, obj_f)
    assert qp._updates >= RESCALE_INTERVAL + 2


def test_subproblem_is_a_plain_record() -> None:
    """A subproblem is data: replacing its affine term (the second-order correction) re-solves it."""
    planner = SCPPlanner(ScpConfig(dynamics="lagrangian", params=MARS, u_max=MARS.torque_max, N=20))
    st = _perturbed_state(planner, 1, 0.2)
    sub = planner.subproblem(st)
    a = planner.solve_subproblem(sub)
    b = planner.solve_subproblem(replace(sub, c=sub.c + 1e-3))
    assert a.status == b.status == "solved" and not np.allclose(a.xs, b.xs)
