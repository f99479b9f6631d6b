"""Physical bounds (reachboom_gym.perturbations.bounds): bang-bang times, unavoidable exits, holdability."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachboom_gym.backends.sim import SimBackend
from reachboom_gym.model import BoomParams, jacobian
from reachboom_gym.perturbations import PushBackend
from reachboom_gym.perturbations.bounds import (
    brakeable_impulse,
    holdable,
    min_time_to_rest,
    push_bounds,
    rate_per_impulse,
    unavoidable_range_exit,
)

A = np.array([0.075, 0.075, 0.5])


def test_min_time_from_rest_is_the_textbook_bang_bang_time() -> None:
    t = min_time_to_rest([0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [0.3, -0.3, 1.5], A)
    np.testing.assert_allclose(t, 2 * np.sqrt(np.array([0.3, 0.3, 1.0]) / A))
    # already at rest at the target: no time; moving through it: at least the braking time
    assert min_time_to_rest([1, 1, 1], [0, 0, 0], [1, 1, 1], A).tolist() == [0.0, 0.0, 0.0]
    assert np.all(min_time_to_rest([0, 0, 1], [0.1, -0.1, 0.2], [0, 0, 1], A) > np.array([0.1, 0.1, 0.2]) / A)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-1.0, 1.0),
    st.floats(-0.5, 0.5),
    st.floats(-1.0, 1.0),
    st.floats(0.05, 1.0),
)
def test_min_time_is_reached_by_the_bang_bang_control_and_never_beaten(
    q0: float, v0: float, qt: float, a: float
) -> None:
    t = float(min_time_to_rest([q0, 0, 0], [v0, 0, 0], [qt, 0, 0], [a, 1, 1])[0])
    assert t >= abs(v0) / a - 1e-9  # can never stop faster than braking all the way
    # simulate the switching law with a fine step: it arrives at rest at the target at time t
    h, q, v, time = 1e-4, q0, v0, 0.0
    while time < t - 1e-12:
        s = (qt - q) - v * abs(v) / (2 * a)
        u = a * np.sign(s) if abs(s) > 1e-9 else -a * np.sign(v)
        q, v, time = q + h * v + 0.5 * h * h * u, v + h * u, time + h
    assert abs(q - qt) < 2e-3 and abs(v) < 2e-3 * max(1.0, a)


def test_unavoidable_range_exit_is_the_braking_distance_against_the_stop() -> None:
    lo, hi = [-1.0, -1.0, 0.05], [1.0, 1.0, 2.0]
    # 0.45 rad/s toward a stop 1 rad away brakes in 0.45^2 / (2 * 0.075) = 1.35 rad: exits
    assert unavoidable_range_exit([0.0, 0.0, 1.0], [0.45, 0.0, 0.0], lo, hi, A).tolist() == [
        True,
        False,
        False,
    ]
    # the same speed away from the near stop is fine, and so is a slow approach
    assert not unavoidable_range_exit([0.9, 0.0, 1.0], [-0.45, 0.0, 0.0], lo, hi, A).any()
    assert not unavoidable_range_exit([0.9, 0.0, 1.0], [0.1, 0.0, 0.0], lo, hi, A).any()
    with pytest.raises(ValueError, match="a_max"):
        unavoidable_range_exit([0, 0, 1], [0, 0, 0], lo, hi, [0.0, 1.0, 1.0])


def test_push_bounds_combine_the_exit_and_the_return_time() -> None:
    p = BoomParams()
    x = np.array([0.0, 1.4, 1.0, 0.0, 0.5, 0.0])  # near the theta2 stop (pi/2), moving toward it
    b = push_bounds(x, [0.0, 0.0, 1.0], 10.0, p, A)
    assert b["unavoidable_exit"] and b["min_return_time"] > 10.0 and b["too_late"]
    b = push_bounds(np.array([0.0, 0.0, 1.0, 0.0, 0.01, 0.0]), [0.0, 0.0, 1.0], 10.0, p, A)
    assert not b["unavoidable_exit"] and not b["too_late"]


def test_rate_per_impulse_is_the_push_law_in_its_worst_direction() -> None:
    p = BoomParams()
    push = PushBackend(SimBackend(p, "accel", 0.1), 0.01, p)
    q = np.array([0.3, -0.4, 0.7])
    r = rate_per_impulse(p, q, q, samples=2)  # a one-pose box
    J = jacobian(q)
    for i in range(3):
        worst = J[:, i] / np.linalg.norm(J[:, i])  # the direction that spins joint i fastest
        jump = push.jump(np.r_[q, 0, 0, 0], worst)
        assert jump[i] == pytest.approx(r[i], rel=1e-12)
        rng_dirs = np.random.default_rng(i).normal(size=(50, 3))
        rng_dirs /= np.linalg.norm(rng_dirs, axis=1, keepdims=True)
        assert max(abs(push.jump(np.r_[q, 0, 0, 0], d)[i]) for d in rng_dirs) <= r[i] * (1 + 1e-12)
    # a box's worst case is at least every pose's in it
    box = rate_per_impulse(p, [0.0, -1.2, 0.05], [0.0, 0.6, 2.0])
    assert np.all(box >= r)
    with pytest.raises(ValueError, match="q_low must be <= q_high"):
        rate_per_impulse(p, [0, 0.5, 1], [0, 0.4, 1])


def test_brakeable_impulse_is_the_edge_of_unavoidable_exit() -> None:
    p = BoomParams()
    lo, hi = np.array([-1.0, -1.2, 0.3]), np.array([1.0, 0.6, 1.8])
    bound = brakeable_impulse(p, A, lo, hi, d3_range=(p.d_min, p.d_max))
    assert 0.012 < bound < 0.03  # the push envelope's top level and the first stress level
    # theta2 decides: its stop is 0.37 rad past the box, and the worst rate jump is at a short boom
    r = rate_per_impulse(p, [lo[0], lo[1], p.d_min], [hi[0], hi[1], p.d_max])
    margin = lo[1] - p.q_min[1]
    assert bound == pytest.approx(np.sqrt(2 * A[1] * margin) / r[1], rel=1e-12)
    # from rest at the box's edge, a joint rate of bound * r brakes exactly at the stop; 1 % more exits
    q = np.array([0.0, lo[1], 1.0])
    for scale, exits in ((0.99, False), (1.01, True)):
        qd = np.array([0.0, -scale * bound * r[1], 0.0])
        assert bool(unavoidable_range_exit(q, qd, p.q_min, p.q_max, A)[1]) is exits
    # a bigger actuator limit brakes a bigger push; the box alone (no short boom) is a looser bound
    assert brakeable_impulse(p, 2 * A, lo, hi, (p.d_min, p.d_max)) == pytest.approx(np.sqrt(2) * bound)
    assert brakeable_impulse(p, A, lo, hi) >= bound
    with pytest.raises(ValueError, match="inside the joint range"):
        brakeable_impulse(p, A, [-1.0, -1.6, 0.3], hi)
    with pytest.raises(ValueError, match="d3_range"):
        brakeable_impulse(p, A, lo, hi, (0.0, 1.0))
    with pytest.raises(ValueError, match="a_max"):
        brakeable_impulse(p, [0.0, 1.0, 1.0], lo, hi)


def test_holdable_follows_the_gravity_load() -> None:
    q_far = [0.0, 0.0, 2.0]  # fully deployed
    assert holdable(q_far, BoomParams.with_gravity("zero"))
    earth, mars = BoomParams.with_gravity("earth"), BoomParams.with_gravity("mars")
    # some goal is holdable on Mars and not on Earth (the XL430 stall torque)
    qs = [[t1, t2, d] for t1 in (0.0, 0.5, 1.5) for t2 in (-1.0, 0.0, 1.0) for d in (1.0, 1.5, 2.0)]
    both = [(holdable(q, mars), holdable(q, earth)) for q in qs]
    assert any(m and not e for m, e in both) and not any(e and not m for m, e in both)
    assert holdable(q_far, earth, torque_max=[1e6, 1e6, 1e6])
