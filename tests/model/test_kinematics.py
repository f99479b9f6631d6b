"""Kinematics laws: FK is the product of the joint transforms, IK inverts FK, Jacobians are derivatives."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from reachboom_gym.model import (
    Z1,
    Z2,
    BoomParams,
    angular_jacobian,
    forward_kinematics,
    frame_transforms,
    inverse_kinematics,
    jacobian,
    rotation,
)

PARAMS = BoomParams()

# Joint configurations on the IK branch (theta2 <= pi/4), away from the z1 singularity and the
# theta1 = +-pi seam, where theta1 is not unique.
q_branch = st.tuples(st.floats(-3.1, 3.1), st.floats(-1.5, np.pi / 4 - 0.05), st.floats(0.05, 2.0)).map(
    np.array
)


def paper_position(q: np.ndarray) -> np.ndarray:
    """The paper's printed closed form of p_E (§3.1)."""
    t1, t2, d3 = q
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    return np.array(
        [
            0.5 * d3 * (s2 * (c1 + 1) - c2 * (c1 - 1)),
            -s1 / np.sqrt(2) * d3 * (c2 - s2),
            0.5 * d3 * (c2 * (c1 + 1) - s2 * (c1 - 1)),
        ]
    )


@given(q_branch)
def test_fk_is_product_of_rotations_and_translation(q: np.ndarray) -> None:
    r = rotation(Z1, q[0]) @ rotation(Z2, q[1])
    expected = r @ np.array([0.0, 0.0, q[2]])
    np.testing.assert_allclose(forward_kinematics(q), expected, atol=1e-12)
    np.testing.assert_allclose(forward_kinematics(q), paper_position(q), atol=1e-12)
    np.testing.assert_allclose(frame_transforms(q)[:3, 3], expected, atol=1e-12)


@given(q_branch)
def test_ik_inverts_fk(q: np.ndarray) -> None:
    np.testing.assert_allclose(inverse_kinematics(forward_kinematics(q), PARAMS), q, atol=1e-9)


@given(arrays(float, 3, elements=st.floats(-1.2, 1.2)).filter(lambda p: 0.06 < np.linalg.norm(p) < 1.99))
def test_fk_of_ik_is_identity(p: np.ndarray) -> None:
    np.testing.assert_allclose(forward_kinematics(inverse_kinematics(p, PARAMS)), p, atol=1e-9)


def test_paper_points() -> None:
    np.testing.assert_allclose(inverse_kinematics([0.5, 0.5, 1.5]), [-0.6155, 0.2359, 1.6583], atol=1e-4)
    np.testing.assert_allclose(inverse_kinematics([0.0, 0.0, 0.05]), [0.0, 0.0, 0.05], atol=1e-12)
    # the paper's arctan loses the quadrant when z < x; atan2 does not
    p = np.array([0.9, -0.2, 0.1])
    np.testing.assert_allclose(forward_kinematics(inverse_kinematics(p)), p, atol=1e-12)


def test_batched_shapes() -> None:
    q = np.random.default_rng(0).uniform([-1, -1, 0.1], [1, 0.5, 1.9], size=(4, 5, 3))
    assert forward_kinematics(q).shape == (4, 5, 3)
    assert jacobian(q).shape == (4, 5, 3, 3)
    assert angular_jacobian(q).shape == (4, 5, 3, 3)
    assert inverse_kinematics(forward_kinematics(q)).shape == (4, 5, 3)
    np.testing.assert_allclose(forward_kinematics(q)[2, 3], forward_kinematics(q[2, 3]))


@given(q_branch)
def test_linear_jacobian_matches_finite_differences(q: np.ndarray) -> None:
    eps = 1e-6
    num = np.stack(
        [(forward_kinematics(q + eps * e) - forward_kinematics(q - eps * e)) / (2 * eps) for e in np.eye(3)],
        axis=-1,
    )
    np.testing.assert_allclose(jacobian(q), num, atol=1e-7)


@given(q_branch, arrays(float, 3, elements=st.floats(-1, 1)))
def test_angular_jacobian_matches_rotation_rate(q: np.ndarray, qd: np.ndarray) -> None:
    eps = 1e-6

    def rot(qq: np.ndarray) -> np.ndarray:
        return frame_transforms(qq)[:3, :3]

    rdot = (rot(q + eps * qd) - rot(q - eps * qd)) / (2 * eps)
    w_hat = rdot @ rot(q).T
    omega = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
    np.testing.assert_allclose(angular_jacobian(q) @ qd, omega, atol=1e-7)


@pytest.mark.parametrize(
    ("p", "match"),
    [
        ([np.nan, 0.0, 1.0], "finite"),
        ([np.inf, 0.0, 1.0], "finite"),
        ([0.0, 0.0, 0.0], "origin"),
        ([0.0, 0.0, 2.5], r"\|p\| = 2.5 m.*\[0.05, 2\]"),
        ([0.0, 0.0, 0.01], r"\|p\| = 0.01 m"),
        ([1.0, 2.0], "shape"),
    ],
)
def test_ik_rejects_bad_points(p: list[float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        inverse_kinematics(p, PARAMS)


def test_fk_rejects_bad_shape() -> None:
    with pytest.raises(ValueError, match="shape"):
        forward_kinematics([1.0, 2.0])


@given(q=q_branch)
def test_direction_basis_gives_u_and_its_derivatives(q: np.ndarray) -> None:
    """trig_basis @ DIRECTION_BASIS = u, du/dt1, du/dt2 (direction_derivatives) and the 2nd derivatives."""
    from reachboom_gym.model.kinematics import DIRECTION_BASIS, direction_derivatives, trig_basis

    t1, t2 = q[0], q[1]
    vecs = np.einsum("b,vab->va", trig_basis(np.array(t1), np.array(t2)), DIRECTION_BASIS)
    u, du1, du2 = direction_derivatives(np.array(t1), np.array(t2))
    np.testing.assert_allclose(vecs[:3], np.stack((u, du1, du2)), atol=1e-15)
    eps = 1e-6
    d11 = (
        direction_derivatives(np.array(t1 + eps), np.array(t2))[1]
        - direction_derivatives(np.array(t1 - eps), np.array(t2))[1]
    ) / (2 * eps)
    d12 = (
        direction_derivatives(np.array(t1), np.array(t2 + eps))[1]
        - direction_derivatives(np.array(t1), np.array(t2 - eps))[1]
    ) / (2 * eps)
    np.testing.assert_allclose(vecs[3], d11, atol=1e-8)
    np.testing.assert_allclose(vecs[4], d12, atol=1e-8)
