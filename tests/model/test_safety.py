"""Boom-root bending moment: Jacobians = finite differences, the rod integral, joint-torque consistency."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from policies.constraints import BendingMomentConstraint, StageConstraint
from reachboom_gym.model import BoomParams, angular_jacobian, boom_direction, dynamics
from reachboom_gym.model.safety import (
    bending_moment,
    bending_moment_jacobians,
    mass_moments,
    root_moment,
    root_moment_from_accel,
    root_moment_jacobians,
    static_bending_moment,
)

EARTH = BoomParams()
MARS = BoomParams.with_gravity("mars")
MODELS = ["lagrangian", "paper", "accel"]

q_range = st.tuples(st.floats(-np.pi, np.pi), st.floats(-np.pi / 2, np.pi / 2), st.floats(0.05, 2.0)).map(
    np.array
)
state = st.tuples(q_range, st.tuples(*[st.floats(-1.0, 1.0)] * 3).map(np.array)).map(np.concatenate)
inputs = st.tuples(*[st.floats(-2.0, 2.0)] * 3).map(np.array)


def _fd(fun, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    return np.stack([(fun(x + eps * e) - fun(x - eps * e)) / (2 * eps) for e in np.eye(x.shape[-1])], -1)


@pytest.mark.parametrize("model", MODELS)
@given(x=state, u=inputs)
def test_moment_jacobians_match_finite_differences(model: str, x: np.ndarray, u: np.ndarray) -> None:
    m, mx, mu = root_moment_jacobians(x, u, MARS, model)
    np.testing.assert_allclose(m, root_moment(x, u, MARS, model), rtol=1e-12, atol=1e-12)
    fdx = _fd(lambda xx: root_moment(xx, u, MARS, model), x)
    fdu = _fd(lambda uu: root_moment(x, uu, MARS, model), u)
    scale = 1.0 + np.abs(fdx).max()
    np.testing.assert_allclose(mx, fdx, atol=1e-6 * scale)
    np.testing.assert_allclose(mu, fdu, atol=1e-6 * (1.0 + np.abs(fdu).max()))


@pytest.mark.parametrize("model", ["lagrangian", "paper"])
@given(x=state, u=inputs)
def test_norm_gradient_matches_finite_differences(model: str, x: np.ndarray, u: np.ndarray) -> None:
    norm, gx, gu = bending_moment_jacobians(x, u, EARTH, model)
    np.testing.assert_allclose(norm, bending_moment(x, u, EARTH, model), rtol=1e-12, atol=1e-12)
    if norm < 1e-3:  # the norm is not differentiable at 0
        return
    fdx = _fd(lambda xx: bending_moment(xx, u, EARTH, model), x)
    fdu = _fd(lambda uu: bending_moment(x, uu, EARTH, model), u)
    np.testing.assert_allclose(gx, fdx, atol=1e-5 * (1.0 + np.abs(fdx).max()))
    np.testing.assert_allclose(gu, fdu, atol=1e-5 * (1.0 + np.abs(fdu).max()))


def test_batched_equals_single() -> None:
    rng = np.random.default_rng(1)
    xs = np.column_stack((rng.uniform(-3, 3, 7), rng.uniform(-1.5, 1.5, 7), rng.uniform(0.05, 2, 7)))
    xs = np.column_stack((xs, rng.normal(size=(7, 3))))
    us = rng.normal(size=(7, 3))
    m, mx, mu = root_moment_jacobians(xs, us, EARTH)
    for k in range(7):
        mk, mxk, muk = root_moment_jacobians(xs[k], us[k], EARTH)
        np.testing.assert_allclose(m[k], mk)
        np.testing.assert_allclose(mx[k], mxk)
        np.testing.assert_allclose(mu[k], muk)


@given(x=state, u=inputs)
def test_gimbal_torques_are_projections_of_root_moment(x: np.ndarray, u: np.ndarray) -> None:
    """Lagrangian model: z1 . M = tau1 - a1 qdd1 and z2' . M = tau2 - a2 qdd2; M has no torsion."""
    qdd = dynamics(x, u, EARTH, "lagrangian")[3:]
    m = root_moment(x, u, EARTH, "lagrangian")
    jw = angular_jacobian(x[:3])
    arm = np.asarray(EARTH.armature)
    np.testing.assert_allclose(jw[:, :2].T @ m, u[:2] - arm[:2] * qdd[:2], atol=1e-10)
    assert abs(m @ boom_direction(x[:3])) <= 1e-10 * (1.0 + np.abs(m).max())


@given(x=state, qdd=inputs)
def test_equals_rod_integral_of_material_accelerations(x: np.ndarray, qdd: np.ndarray) -> None:
    """Quadrature of s u x (a(s) - g) dm, with a(s) the numerical 2nd derivative of material points."""
    h = 1e-4
    s_nodes, w_nodes = np.polynomial.legendre.leggauss(6)  # exact for the cubic-in-s integrand
    d3 = x[2]
    s0 = 0.5 * d3 * (s_nodes + 1.0)
    w = 0.5 * d3 * w_nodes

    def positions(t: float) -> np.ndarray:
        q = x[:3] + x[3:] * t + 0.5 * qdd * t * t
        # material points slide out with the boom: s(t) = s0 + d3(t) - d3(0); the last one is the tip
        s = np.append(s0, d3) + (q[2] - d3)
        return s[:, None] * boom_direction(q)

    acc = (positions(h) - 2.0 * positions(0.0) + positions(-h)) / (h * h)
    r = positions(0.0)
    loads = acc - MARS.gravity_vector
    dm = np.append(MARS.boom_density * w, MARS.ee_mass)
    expected = np.sum(dm[:, None] * np.cross(r, loads), axis=0)
    got = root_moment_from_accel(x, qdd, MARS)
    np.testing.assert_allclose(got, expected, atol=2e-5 * (1.0 + np.abs(expected).max()))


def test_static_moment_of_a_horizontal_and_a_vertical_boom() -> None:
    # theta2 = pi/2 with theta1 = 0 points the boom along +x (horizontal); q = 0 points it up.
    q_h = np.array([0.0, np.pi / 2, 1.5])
    np.testing.assert_allclose(boom_direction(q_h), [1.0, 0.0, 0.0], atol=1e-12)
    s1, _ = mass_moments(1.5, EARTH)
    np.testing.assert_allclose(static_bending_moment(q_h, EARTH), s1 * 9.81)
    np.testing.assert_allclose(s1, 0.1042 * 1.5 + 0.06 * 1.5**2)
    assert static_bending_moment(np.array([0.0, 0.0, 1.5]), EARTH) == pytest.approx(0.0, abs=1e-12)
    # holding still against gravity with the gravity-compensating torque gives the static moment
    from reachboom_gym.model import gravity_torque

    x = np.concatenate((q_h, np.zeros(3)))
    np.testing.assert_allclose(bending_moment(x, gravity_torque(q_h, EARTH), EARTH), s1 * 9.81)


def test_moment_grows_with_extension_under_the_same_angular_acceleration() -> None:
    qdd = np.array([0.3, 0.0, 0.0])
    short = np.array([0.0, 0.0, 0.3, 0, 0, 0])
    long = np.array([0.0, 0.0, 1.8, 0, 0, 0])
    zero_g = BoomParams.with_gravity("zero")
    m_short = np.linalg.norm(root_moment_from_accel(short, qdd, zero_g))
    m_long = np.linalg.norm(root_moment_from_accel(long, qdd, zero_g))
    _, s2_short = mass_moments(0.3, zero_g)
    _, s2_long = mass_moments(1.8, zero_g)
    assert m_long / m_short == pytest.approx(s2_long / s2_short)


def test_constraint_protocol_shapes_and_values() -> None:
    con = BendingMomentConstraint(MARS, "lagrangian")
    assert isinstance(con, StageConstraint)
    assert con.name == "bending_moment" and con.limit == MARS.bending_moment_max
    rng = np.random.default_rng(3)
    xs = np.column_stack((rng.uniform(-1, 1, 11), rng.uniform(-1, 0.6, 11), rng.uniform(0.1, 2, 11)))
    xs = np.column_stack((xs, 0.1 * rng.normal(size=(11, 3))))
    us = rng.normal(size=(11, 3))
    g, gx, gu = con.evaluate(xs, us)
    assert g.shape == (11, 1) and gx.shape == (11, 1, 6) and gu.shape == (11, 1, 3)
    np.testing.assert_allclose(g[:, 0], bending_moment(xs, us, MARS) - MARS.bending_moment_max)
    assert BendingMomentConstraint(MARS, moment_max=1.0).evaluate(xs, us)[0][0, 0] == pytest.approx(
        g[0, 0] + MARS.bending_moment_max - 1.0
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"model": "torque"}, "unknown dynamics model"), ({"moment_max": -1.0}, "moment_max")],
)
def test_constraint_rejects_bad_settings(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BendingMomentConstraint(MARS, **kwargs)


def test_bad_shapes_raise() -> None:
    con = BendingMomentConstraint(MARS)
    with pytest.raises(ValueError, match="xs"):
        con.evaluate(np.zeros((5, 6)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="x must have shape"):
        root_moment(np.zeros(5), np.zeros(3), MARS)
    with pytest.raises(ValueError, match="u must have shape"):
        root_moment(np.zeros(6), np.zeros(2), MARS)


def test_constraint_reuses_shifted_rows() -> None:
    """The MPC pattern (previous plan shifted by one, new first state) and partial overlaps: the same
    values as a fresh evaluation (reused rows bit for bit, the few new ones to round-off)."""
    rng = np.random.default_rng(5)
    n = 30
    xs = np.column_stack(
        (rng.uniform(-2, 2, n), rng.uniform(-1.2, 0.6, n), rng.uniform(0.1, 1.9, n), rng.normal(size=(n, 3)))
    )
    us = rng.normal(size=(n, 3))
    con = BendingMomentConstraint(MARS, "lagrangian")
    fresh = BendingMomentConstraint(MARS, "lagrangian")
    con.evaluate(xs, us)
    shifted_x = np.vstack((xs[1:], xs[-1:]))
    shifted_u = np.vstack((us[1:], us[-1:]))
    shifted_x[0] = [0.1, -0.3, 0.8, 0.2, 0.0, -0.1]  # the measured state
    variants = [(shifted_x, shifted_u), (shifted_x, shifted_u), (xs, us)]
    changed_x = xs.copy()
    changed_x[::3, 3] += 0.1  # a third of the rows changed
    variants.append((changed_x, us))
    variants.append((xs[::-1].copy(), us))  # nothing in common (row order reversed)
    for vx, vu in variants:
        got = con.evaluate(vx, vu)
        want = fresh.evaluate(vx, vu)
        fresh._memo.clear()
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    # what the caller gets is its own copy: writing into it does not change later answers
    g, gx, _ = con.evaluate(xs, us)
    gx[:] = 0.0
    np.testing.assert_array_equal(con.evaluate(xs, us)[1], fresh.evaluate(xs, us)[1])


@pytest.mark.parametrize("model", ["lagrangian", "paper"])
@pytest.mark.parametrize("gravity", ["earth", "mars", "moon", "zero"])
@pytest.mark.parametrize("armature", [True, False])
@settings(max_examples=40, deadline=None)
@given(x=state, u=inputs)
def test_scalar_bending_row_equals_batched(
    model: str, gravity: str, armature: bool, x: np.ndarray, u: np.ndarray
) -> None:
    from reachboom_gym.model.scalar import bending_row_scalar

    p = BoomParams.with_gravity(gravity, **({} if armature else {"armature": (0.0, 0.0, 0.0)}))
    r = bending_row_scalar(x.tolist(), u.tolist(), p, model)
    try:
        with np.errstate(all="ignore"):
            norm, gx, gu = bending_moment_jacobians(x[None], u[None], p, model)
    except ValueError:  # singular mass matrix (zero armature at theta2 = pi/4): the scalar path declines
        assert r is None
        return
    ref = np.r_[norm[0], gx[0], gu[0]]
    if not np.all(np.isfinite(ref)):
        assert r is None
        return
    assert r is not None
    got = np.r_[r[0], r[1], r[2]]
    if norm[0] < 1e-9:  # |M| has no gradient at 0: the directions are round-off; compare the norm only
        assert abs(got[0] - ref[0]) <= 1e-12
        return
    # the gradients contain M / |M|: round-off in M (~1e-16 N*m) shows up divided by |M|
    tol = (1e-11 + 1e-14 / norm[0]) * (1.0 + np.abs(ref))
    assert np.all(np.abs(got - ref) <= tol), np.max(np.abs(got - ref))
