"""Laws: batching equals looping, clipping bounds every action, SCP plans respect every limit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from policies.pd import PDPolicy
from policies.scp import ScpConfig, SCPPlanner
from reachboom_gym.config import OBS_SIZE
from reachboom_gym.model import BoomParams

U_MAX = np.array([0.075, 0.075, 0.5])
finite = st.floats(-5.0, 5.0, allow_nan=False, width=32)
PLANNER = SCPPlanner(ScpConfig(N=40))  # speed limits on by default


@given(arrays(np.float64, st.tuples(st.integers(1, 6), st.just(OBS_SIZE)), elements=finite), st.booleans())
def test_batch_equals_rows_and_clipping_bounds(obs: np.ndarray, saturate: bool) -> None:
    pol = PDPolicy(U_MAX, saturate=saturate)
    batch, _ = pol.predict(obs)
    rows = np.stack([pol.predict(o)[0] for o in obs])
    np.testing.assert_array_equal(batch, rows)
    if saturate:
        assert np.all(np.abs(batch) <= U_MAX)


@settings(max_examples=15, deadline=None)
@given(
    st.floats(-1.0, 1.0),
    st.floats(-1.2, 0.6),
    st.floats(0.3, 1.8),
    st.floats(-1.0, 1.0),
    st.floats(-1.0, 0.6),
    st.floats(0.1, 1.0),
)
def test_accel_plans_settle_within_all_limits_and_say_whether_they_arrive(
    g1: float, g2: float, g3: float, s1: float, s2: float, s3: float
) -> None:
    x0, xg = np.array([s1, s2, s3, 0, 0, 0]), np.array([g1, g2, g3, 0, 0, 0])
    res = PLANNER.plan(x0, xg)
    assert res.status in ("converged", "goal_not_reached"), res.message
    at_goal = res.final_error <= 0.03 and res.final_speed <= 0.05
    assert at_goal == (res.status == "converged")  # 4 s is often too short: then it says so
    if not at_goal:
        assert res.binding and set(res.binding) <= {"u_max", "qd_max", "q_range"}
    p = BoomParams()
    assert np.all(np.abs(res.inputs) <= U_MAX)
    assert np.all(res.states[:, :3] >= np.array(p.q_min)) and np.all(res.states[:, :3] <= np.array(p.q_max))
    assert np.all(np.abs(res.states[:, 3:]) <= np.array(p.qd_max))
    assert max(res.constraint_max.values()) <= 0.0
    assert np.all(np.diff(res.costs[1:]) <= 1e-9 * max(1.0, res.costs[0]))  # monotone after the first step
