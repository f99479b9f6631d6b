"""The fast sparse-QP path against the cvxpy reference, subproblem by subproblem."""

from __future__ import annotations

import numpy as np
import pytest

from policies.scp import ScpConfig, SCPPlanner
from reachboom_gym.model import BoomParams, forward_kinematics, jacobian
from tests.policies.test_scp import X0, XG, MaxHeight


@pytest.mark.parametrize("model", ["accel", "lagrangian", "paper"])
@pytest.mark.parametrize("solver", ["piqp", "osqp"])
def test_fast_subproblem_equals_cvxpy_reference(model: str, solver: str) -> None:
    params = BoomParams.with_gravity("mars")
    u_max = (0.075, 0.075, 0.5) if model == "accel" else params.torque_max
    # OSQP (ADMM) does not reach its tolerance within its iteration cap on the soft state-limit rows of
    # this far-infeasible iterate (speeds 5x their limits) nor at the torque default virtual-control
    # weight 1e3 (measured: status failed either way); it is checked on hard limits at weight 10
    kw = dict(dynamics=model, params=params, u_max=u_max, virtual_control=True, speed_limits=True,
              constraints=(MaxHeight(1.0),), N=30,
              soft_state_bounds=None if solver == "piqp" else False,
              virtual_control_weight=None if solver == "piqp" else 10.0)  # fmt: skip
    fast = SCPPlanner(ScpConfig(solver=solver, **kw))
    ref = SCPPlanner(ScpConfig(solver="cvxpy", **kw))
    rng = np.random.default_rng(0)
    xs, us = fast.initial_guess(X0, XG)
    us = us + 0.3 * rng.uniform(-1, 1, us.shape) * np.array(u_max)
    xs = fast._rollout(X0, us)
    for radius in (1.0, 0.05):
        st_f, xf, uf, lf, vf, _ = fast.solve_subproblem(X0, XG, xs, us, radius)
        st_r, xr, ur, lr, vr, _ = ref.solve_subproblem(X0, XG, xs, us, radius)
        assert st_f == st_r == "solved"
        assert abs(lf - lr) <= 1e-5 * max(1.0, abs(lr))
        # the optimal value is what is determined sharply; the minimizer is flat along weakly
        # penalized directions (u3 has weight 1e-3), so the plans agree only loosely
        assert np.max(np.abs(xf - xr)) <= 3e-2 * (np.max(np.abs(xr)) + 1.0)
        tol = 1e-4 if solver == "osqp" else 1e-7  # OSQP (ADMM) meets bounds only to ~eps * scale
        assert np.all(np.abs(uf) <= np.array(u_max) + tol)
        ru = radius * fast._input_trust_scale(xs)  # torque models: M_ii(q) / dt per input
        assert np.all(np.abs(uf - np.clip(us, -np.array(u_max), u_max)) <= ru + tol)
        # the trust region's centre: the iterate itself with soft state limits (torque defaults), else
        # the iterate clipped into the limits
        centre = xs if fast.config.soft_state_bounds else np.clip(xs, fast._xmin, fast._xmax)
        excess = np.abs(xf - centre)[1:] - radius
        assert np.max(excess) <= tol, np.max(excess)
        # the fast QP's own solution satisfies its equality rows (dynamics + virtual control)
        z = fast.last_qp_solution
        qp = fast._qp
        assert np.max(np.abs(qp.A_eq.matrix @ z - qp.b_eq)) <= 1e-5 * max(1.0, np.max(np.abs(qp.b_eq)))


def test_qp_is_built_once_and_updated_in_place() -> None:
    params = BoomParams.with_gravity("mars")
    planner = SCPPlanner(ScpConfig(dynamics="lagrangian", params=params, u_max=params.torque_max, N=20))
    planner.plan(X0, XG)
    qp = planner._qp
    data = qp.A_eq.matrix.data.copy()
    planner.plan(X0, XG + np.r_[0.1, 0.0, -0.2, 0, 0, 0])
    assert planner._qp is qp  # same object, same pattern
    assert qp.A_eq.matrix.data.shape == data.shape
    assert not np.array_equal(qp.A_eq.matrix.data, data)  # new linearization written in place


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

    from policies.qp import RESCALE_INTERVAL

    params = BoomParams.with_gravity("mars")
    planner = SCPPlanner(ScpConfig(dynamics="lagrangian", params=params, u_max=params.torque_max, N=20))
    rng = np.random.default_rng(2)
    for k in range(RESCALE_INTERVAL + 3):
        xs, us = planner.initial_guess(X0, XG)
        us = us + 0.2 * rng.uniform(-1, 1, us.shape) * np.array(params.torque_max)
        xs = planner._rollout(X0, us)
        st = planner.solve_subproblem(X0, XG, xs, us, 0.1)[0]
        assert st == "solved", k
        qp = planner._qp
        assert qp is not None
        fresh = piqp.SparseSolver()
        for name in ("eps_abs", "eps_rel", "eps_duality_gap_abs", "eps_duality_gap_rel"):
            setattr(fresh.settings, name, qp.eps)
        fresh.settings.verbose = False
        g_lo = np.full(qp.g_hi.size, -np.inf)
        fresh.setup(qp.H, qp.h, qp.A_eq.matrix, qp.b_eq, qp.G.matrix, g_lo, qp.g_hi, qp.lo, qp.hi)
        assert fresh.solve() == piqp.PIQP_SOLVED
        z, zf = planner.last_qp_solution, np.array(fresh.result.x)
        obj, obj_f = (0.5 * v @ (qp.H @ v) + qp.h @ v for v in (z, zf))
        assert abs(obj - obj_f) <= 1e-6 * max(1.0, abs(obj_f)), (k, obj, obj_f)
    assert planner._qp is not None and planner._qp._updates >= RESCALE_INTERVAL + 2
