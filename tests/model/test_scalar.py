"""The single-state fast path (Python floats) agrees with the batched numpy model to round-off."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reachboom_gym.model import (
    GRAVITY_PRESETS,
    BoomParams,
    coriolis,
    discrete_step,
    dynamics,
    gravity_torque,
    mass_diagonal,
    rollout,
)
from reachboom_gym.model.scalar import qdd_scalar, rk4_scalar, torque_constants

TORQUE = ["paper", "lagrangian"]
TOL = 1e-12  # relative to 1 + |reference|

q_range = st.tuples(st.floats(-np.pi, np.pi), st.floats(-np.pi / 2, np.pi / 2), st.floats(0.05, 2.0))
rates = st.tuples(*[st.floats(-1.0, 1.0)] * 3)
state = st.tuples(q_range, rates).map(lambda t: np.array(t[0] + t[1]))
inputs = st.tuples(*[st.floats(-2.0, 2.0)] * 3).map(np.array)


def _params(gravity: str, armature: bool) -> BoomParams:
    kw = {} if armature else {"armature": (0.0, 0.0, 0.0)}
    return BoomParams.with_gravity(gravity, **kw)


def _close(a: np.ndarray, ref: np.ndarray) -> None:
    err = np.abs(np.asarray(a) - ref) / (1.0 + np.abs(ref))
    assert np.all(err <= TOL), f"max relative difference {np.max(err):.3g}"


CASES = [(m, g, a) for m in TORQUE for g in GRAVITY_PRESETS for a in (True, False)]


@pytest.mark.parametrize(("model", "gravity", "armature"), CASES)
@settings(max_examples=60, deadline=None)
@given(x=state, u=inputs)
def test_scalar_accelerations_equal_the_model_definitions(
    model: str, gravity: str, armature: bool, x: np.ndarray, u: np.ndarray
) -> None:
    """qdd = M^-1 (u - G - C) built from the public mass_diagonal / gravity_torque / coriolis."""
    p = _params(gravity, armature)
    m = mass_diagonal(x[:3], p, model)
    if not np.all(m > 0.0):  # zero armature exactly at theta2 = pi/4: singular, both must say so
        assert qdd_scalar(*x.tolist(), *u.tolist(), torque_constants(p, model)) is None
        return
    ref = (u - gravity_torque(x[:3], p) - coriolis(x, p, model)) / m
    fast = qdd_scalar(*x.tolist(), *u.tolist(), torque_constants(p, model))
    assert fast is not None
    _close(np.array(fast), ref)
    _close(dynamics(x, u, p, model)[3:], ref)  # the batched kernel too
    _close(dynamics(x[None], u[None], p, model)[0, 3:], ref)


@pytest.mark.parametrize(("model", "gravity", "armature"), CASES)
@settings(max_examples=40, deadline=None)
@given(x=state, u=inputs, substeps=st.sampled_from([1, 3, 12]))
def test_single_state_step_equals_batched_step(
    model: str, gravity: str, armature: bool, x: np.ndarray, u: np.ndarray, substeps: int
) -> None:
    p = _params(gravity, armature)
    with np.errstate(all="ignore"):  # zero armature near theta2 = pi/4 can overflow
        try:
            ref = discrete_step(x[None], u[None], 0.1, p, model, substeps)[0]
        except ValueError:  # singular mass matrix met on the way: the fast path raises too
            with pytest.raises(ValueError, match="singular"):
                discrete_step(x, u, 0.1, p, model, substeps)
            return
        out = discrete_step(x, u, 0.1, p, model, substeps)
    assert out.shape == (6,) and out.dtype == np.float64
    if np.all(np.isfinite(ref)):
        _close(out, ref)
    else:  # the batched path's NaN/inf propagate unchanged (the fast path hands over to it)
        np.testing.assert_array_equal(out, ref)


@pytest.mark.parametrize("model", TORQUE)
@pytest.mark.parametrize("gravity", list(GRAVITY_PRESETS))
def test_single_state_rollout_equals_batched_rollout(model: str, gravity: str) -> None:
    p = BoomParams.with_gravity(gravity)
    rng = np.random.default_rng(3)
    x0 = np.array([0.4, -0.6, 1.3, 0.2, -0.1, 0.05])
    us = rng.uniform(-0.5, 0.5, size=(40, 3))
    fast = rollout(x0, us, 0.1, p, model, 2)
    batched = rollout(x0[None], us[None], 0.1, p, model, 2)[0]
    assert fast.shape == (41, 6)
    _close(fast, batched)
    # and step by step
    x = x0
    for k in range(us.shape[0]):
        x = discrete_step(x, us[k], 0.1, p, model, 2)
    np.testing.assert_array_equal(x, fast[-1])


def test_fast_path_hands_over_nan_and_singular_cases_to_the_batched_path() -> None:
    p = BoomParams.with_gravity("mars")
    # a NaN rate makes the next stage's state NaN: NaN out of both paths (not a "singular" error)
    x = np.array([0.1, 0.2, 1.0, np.nan, 0.0, 0.0])
    with np.errstate(invalid="ignore"):
        out = discrete_step(x, np.zeros(3), 0.1, p, "lagrangian")
        ref = discrete_step(x[None], np.zeros((1, 3)), 0.1, p, "lagrangian")[0]
    np.testing.assert_array_equal(out, ref)
    assert np.all(np.isnan(out))
    # a NaN input propagates as in the batched path
    x_ok, u_nan = np.array([0.1, 0.2, 1.0, 0.0, 0.0, 0.0]), np.array([np.nan, 0.0, 0.0])
    with np.errstate(invalid="ignore"):
        out = discrete_step(x_ok, u_nan, 0.1, p, "paper")
        ref = discrete_step(x_ok[None], u_nan[None], 0.1, p, "paper")[0]
    np.testing.assert_array_equal(out, ref)
    assert np.isnan(out[3])
    x_inf = np.array([np.inf, 0.2, 1.0, 0.0, 0.0, 0.0])
    assert rk4_scalar(x_inf.tolist(), [0.0, 0.0, 0.0], 0.1, 1, torque_constants(p, "paper")) is None
    singular = p.replace(armature=(0.0, 0.0, 0.0))
    x_s = np.array([0.2, np.pi / 4, 1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="singular"):
        discrete_step(x_s, np.zeros(3), 0.1, singular, "paper")
    with pytest.raises(ValueError, match="singular"):
        rollout(x_s, np.zeros((3, 3)), 0.1, singular, "paper")


def test_torque_constants_reject_the_accel_model() -> None:
    with pytest.raises(ValueError, match="'accel'.*torque model"):
        torque_constants(BoomParams(), "accel")


def _reference_closed_loop(x0, xs, us, gains, umax, params, model, substeps, box):  # type: ignore[no-untyped-def]
    x = np.array(x0, dtype=float)
    out_x, out_u = [x], []
    for k in range(us.shape[0]):
        u = np.clip(us[k] + gains[k] @ (x - xs[k]), -umax, umax)
        if np.any(x[:3] < box[0]) or np.any(x[:3] > box[1]) or not np.all(np.isfinite(x)):
            x = np.full(6, np.nan)
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                x = discrete_step(x[None], u[None], 0.1, params, model, substeps)[0]  # the batched path
        out_x.append(x)
        out_u.append(u)
    return np.stack(out_x), np.stack(out_u)


@pytest.mark.parametrize("model", ["accel", *TORQUE])
@pytest.mark.parametrize("gravity", ["earth", "mars"])
def test_closed_loop_rollout_equals_the_numpy_loop(model: str, gravity: str) -> None:
    from reachboom_gym.model import closed_loop_rollout

    p = BoomParams.with_gravity(gravity)
    rng = np.random.default_rng(4)
    n = 40
    x0 = np.array([0.3, -0.5, 1.2, 0.1, -0.2, 0.05])
    us = rng.uniform(-0.3, 0.3, size=(n, 3))
    xs = rollout(x0, us, 0.1, p, model, 2) + rng.normal(scale=0.01, size=(n + 1, 6))
    gains = rng.normal(scale=0.5, size=(n, 3, 6))
    umax = np.array(p.torque_max)
    box = (np.asarray(p.q_min) - 10.0, np.asarray(p.q_max) + 10.0)
    got = closed_loop_rollout(x0, xs, us, gains, umax, 0.1, p, model, 2, box)
    want = _reference_closed_loop(x0, xs, us, gains, umax, p, model, 2, box)
    for a, b in zip(got, want, strict=True):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    # re-simulating the applied inputs reproduces the states
    np.testing.assert_allclose(rollout(x0, got[1], 0.1, p, model, 2), got[0], rtol=1e-12, atol=1e-12)
    # a tight box: the rollout stops (NaN from there on), like the loop
    tight = (np.asarray(x0[:3]) - 0.05, np.asarray(x0[:3]) + 0.05)
    wild = 50.0 * gains
    got = closed_loop_rollout(x0, xs, us, wild, umax, 0.1, p, model, 2, tight)
    want = _reference_closed_loop(x0, xs, us, wild, umax, p, model, 2, tight)
    assert np.isnan(got[0][-1]).all()
    for a, b in zip(got, want, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_closed_loop_rollout_rejects_bad_shapes() -> None:
    from reachboom_gym.model import closed_loop_rollout

    p = BoomParams()
    with pytest.raises(ValueError, match="gains"):
        closed_loop_rollout(
            np.zeros(6), np.zeros((4, 6)), np.zeros((3, 3)), np.zeros((2, 3, 6)), [1, 1, 1], 0.1, p
        )
    with pytest.raises(ValueError, match="u_max"):
        closed_loop_rollout(
            np.zeros(6), np.zeros((4, 6)), np.zeros((3, 3)), np.zeros((3, 3, 6)), [1, 0, 1], 0.1, p
        )
