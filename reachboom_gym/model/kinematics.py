"""Kinematics of the RRP boom (paper §3.1), batched over leading axes.

Frames: the base frame has z up (against default gravity). In the reference configuration
(q = 0) the gimbal axes are z1 = [1, 0, 1]/sqrt(2) (theta1) and z2 = [0, 1, 0] (theta2), and the boom
points along z. The end-effector position is ``p = R_z1(theta1) @ R_z2(theta2) @ [0, 0, d3]``.

Closed forms (derived in ``docs`` of this module, checked against the product of rotations in the
tests). With u the boom's unit direction, c_i = cos(theta_i), s_i = sin(theta_i)::

    u = [ (s2 (c1 + 1) - c2 (c1 - 1)) / 2,
          -s1 (c2 - s2) / sqrt(2),
          (c2 (c1 + 1) - s2 (c1 - 1)) / 2 ]          (the paper's p_E / d3)

Inverse kinematics: z1 . u = (c2 + s2)/sqrt(2) is unchanged by theta1, and the part of u normal to
z1 has length |sin(theta2 - pi/4)| and angle theta1 in the plane spanned by b = [1, 0, -1]/sqrt(2) and
e_y. On the branch theta2 <= pi/4 (the paper's, which contains the whole reference workspace)::

    theta1 = atan2(-sqrt(2) y, z - x)
    theta2 = pi/4 - atan2(sqrt(y^2 + (x - z)^2 / 2), (x + z)/sqrt(2))
    d3     = |p|

The paper prints ``arctan(-sqrt(2) y / (-x + z))``, which loses the quadrant when z < x; atan2 does not.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.model.params import BoomParams

SQRT2 = np.sqrt(2.0)
#: Axis of theta1 in the base frame.
Z1 = np.array([1.0, 0.0, 1.0]) / SQRT2
#: Axis of theta2 in the reference configuration.
Z2 = np.array([0.0, 1.0, 0.0])

FloatArray = NDArray[np.float64]


def _split_q(q: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (3,):
        raise ValueError(f"q must have shape (..., 3) [theta1 rad, theta2 rad, d3 m], got {q.shape}")
    return q[..., 0], q[..., 1], q[..., 2]


def boom_direction(q: ArrayLike) -> FloatArray:
    """Unit vector along the boom, (..., 3), for joint positions q (..., 3) [rad, rad, m]."""
    t1, t2, _ = _split_q(q)
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    return np.stack(
        (
            0.5 * (s2 * (c1 + 1.0) - c2 * (c1 - 1.0)),
            -s1 * (c2 - s2) / SQRT2,
            0.5 * (c2 * (c1 + 1.0) - s2 * (c1 - 1.0)),
        ),
        axis=-1,
    )


def forward_kinematics(q: ArrayLike) -> FloatArray:
    """End-effector position p_E (..., 3) in m for joint positions q (..., 3) [rad, rad, m]."""
    q = np.asarray(q, dtype=float)
    return boom_direction(q) * q[..., 2:3]


def rotation(axis: ArrayLike, angle: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) about a unit ``axis`` (3,) by ``angle`` (...) rad (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    th = np.asarray(angle, dtype=float)[..., None, None]
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(th) * k + (1.0 - np.cos(th)) * (k @ k)


def frame_transforms(q: ArrayLike) -> FloatArray:
    """Homogeneous base-to-end-effector transform (..., 4, 4): R_z1(t1) R_z2(t2) Trans_z(d3)."""
    t1, t2, d3 = _split_q(q)
    r = rotation(Z1, t1) @ rotation(Z2, t2)
    out = np.zeros(r.shape[:-2] + (4, 4))
    out[..., :3, :3] = r
    out[..., :3, 3] = r[..., :, 2] * d3[..., None]
    out[..., 3, 3] = 1.0
    return out


def inverse_kinematics(p: ArrayLike, params: BoomParams | None = None) -> FloatArray:
    """Joint positions q (..., 3) [rad, rad, m] reaching positions p (..., 3) in m.

    Returns the branch theta2 <= pi/4. Raises ``ValueError`` for NaN/inf, for the origin, and for
    points whose distance is outside ``[params.d_min, params.d_max]`` (default :class:`BoomParams`).
    """
    params = params or BoomParams()
    p = np.asarray(p, dtype=float)
    if p.shape[-1:] != (3,):
        raise ValueError(f"p must have shape (..., 3) [x, y, z] m, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"p must be finite, got {p!r}")
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    r = np.sqrt(x * x + y * y + z * z)
    if np.any(r == 0.0):
        raise ValueError("p = [0, 0, 0] (the origin) has no inverse kinematics: the boom has length 0")
    tol = 1e-9  # m: round-off of FK at the ends of the range
    bad = (r < params.d_min - tol) | (r > params.d_max + tol)
    if np.any(bad):
        worst = np.asarray(r)[bad].flat[0]
        raise ValueError(
            f"point out of reach: |p| = {worst:.6g} m, the boom reaches "
            f"[{params.d_min:.6g}, {params.d_max:.6g}] m"
        )
    t1 = np.arctan2(-SQRT2 * y, z - x)
    t2 = np.pi / 4 - np.arctan2(np.sqrt(y * y + 0.5 * (x - z) ** 2), (x + z) / SQRT2)
    return np.stack((t1, t2, np.clip(r, params.d_min, params.d_max)), axis=-1)


def jacobian(q: ArrayLike) -> FloatArray:
    """Linear-velocity Jacobian dp_E/dq (..., 3, 3); columns in m/rad, m/rad, 1 (m/m)."""
    t1, t2, d3 = _split_q(q)
    u, du1, du2 = direction_derivatives(t1, t2)
    return np.stack((du1 * d3[..., None], du2 * d3[..., None], u), axis=-1)


def direction_derivatives(t1: FloatArray, t2: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The boom direction u and its partials du/dtheta1 = z1 x u, du/dtheta2, each (..., 3)."""
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    u = np.stack(
        (
            0.5 * (s2 * (c1 + 1.0) - c2 * (c1 - 1.0)),
            -s1 * (c2 - s2) / SQRT2,
            0.5 * (c2 * (c1 + 1.0) - s2 * (c1 - 1.0)),
        ),
        axis=-1,
    )
    du1 = np.stack(
        (-0.5 * s1 * (s2 - c2), -c1 * (c2 - s2) / SQRT2, -0.5 * s1 * (c2 - s2)),
        axis=-1,
    )
    du2 = np.stack(
        (
            0.5 * (c2 * (c1 + 1.0) + s2 * (c1 - 1.0)),
            s1 * (c2 + s2) / SQRT2,
            0.5 * (-s2 * (c1 + 1.0) - c2 * (c1 - 1.0)),
        ),
        axis=-1,
    )
    return u, du1, du2


_R = 1.0 / SQRT2
#: The boom direction u and its derivatives u, du/dtheta1, du/dtheta2, d2u/dtheta1^2, d2u/dtheta1 dtheta2
#: (5, 3 axes, 6) in the basis [c2, s2, c1 c2, c1 s2, s1 c2, s1 s2] of :func:`trig_basis` (from the closed
#: form of u, du/dtheta1 = z1 x u, d2u/dtheta1^2 = z1 (z1 . u) - u, d2u/dtheta1 dtheta2 = z1 x du/dtheta2).
DIRECTION_BASIS = np.array(
    [
        [[0.5, 0.5, -0.5, 0.5, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, -_R, _R], [0.5, 0.5, 0.5, -0.5, 0.0, 0.0]],
        [[0.0, 0.0, 0.0, 0.0, 0.5, -0.5], [0.0, 0.0, -_R, _R, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, -0.5, 0.5]],
        [[0.5, -0.5, 0.5, 0.5, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, _R, _R], [0.5, -0.5, -0.5, -0.5, 0.0, 0.0]],
        [[0.0, 0.0, 0.5, -0.5, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, _R, -_R], [0.0, 0.0, -0.5, 0.5, 0.0, 0.0]],
        [[0.0, 0.0, 0.0, 0.0, -0.5, -0.5], [0.0, 0.0, _R, _R, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.5, 0.5]],
    ]
)
DIRECTION_BASIS.setflags(write=False)


def trig_basis(t1: FloatArray, t2: FloatArray) -> FloatArray:
    """[c2, s2, c1 c2, c1 s2, s1 c2, s1 s2] (..., 6) of gimbal angles (...) rad (see DIRECTION_BASIS)."""
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    out = np.empty(np.shape(c1) + (6,))
    out[..., 0], out[..., 1] = c2, s2
    np.multiply(c1, c2, out=out[..., 2])
    np.multiply(c1, s2, out=out[..., 3])
    np.multiply(s1, c2, out=out[..., 4])
    np.multiply(s1, s2, out=out[..., 5])
    return out


def angular_jacobian(q: ArrayLike) -> FloatArray:
    """Angular-velocity Jacobian (..., 3, 3) of the boom: omega = J_w @ qdot, rad/s per joint rate.

    Columns: z1 (theta1's axis, fixed), R_z1(theta1) z2 (theta2's axis, carried by theta1) and 0 (the
    prismatic joint does not rotate the boom). The paper's printed J_w has other entries; this is
    [z1, z2(theta1), 0] worked out.
    """
    t1, _, _ = _split_q(q)
    c1, s1 = np.cos(t1), np.sin(t1)
    z1 = np.broadcast_to(Z1, c1.shape + (3,))
    # R_z1(t1) e_y = e_y c1 + (z1 x e_y) s1, z1 x e_y = [-1, 0, 1]/sqrt(2), z1 . e_y = 0.
    z2 = np.stack((-s1 / SQRT2, c1, s1 / SQRT2), axis=-1)
    return np.stack((z1, z2, np.zeros_like(z2)), axis=-1)
