"""Physical parameters of the RRP boom (SI units throughout).

Every number has a source, given next to it. The paper is "Robust and Safe Trajectory Planning for an
Extendable Boom Manipulator" (ReachBot); "the authors' code" is their public ReachBotSim repository.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Gravity magnitudes in m/s^2 for the presets accepted everywhere a ``gravity`` name is taken.
GRAVITY_PRESETS: dict[str, float] = {
    "earth": 9.81,
    "mars": 3.721,
    "moon": 1.62,
    "zero": 0.0,
}

#: XL430-W250-T: stall torque at 12 V (e-Manual), N*m.
XL430_STALL_TORQUE = 1.5
#: XL430-W250-T: no-load speed at 12 V (e-Manual), rad/s (61 rpm).
XL430_NO_LOAD_SPEED = 61.0 * 2.0 * np.pi / 60.0
#: XL430-W250-T gear ratio (e-Manual).
XL430_GEAR_RATIO = 258.5
#: Rotor inertia of the XL430's coreless-class DC motor, kg*m^2. Not published by the maker; 1e-7
#: kg*m^2 (1 g*cm^2) is typical of 12 V motors of its size, so treat it as an order-of-magnitude value.
XL430_ROTOR_INERTIA = 1.0e-7
#: Boom length paid out per deployer-motor turn, m (authors' calibration: 4.12e-5 m/tick * 4096).
BOOM_LENGTH_PER_TURN = 4.12e-5 * 4096
#: Effective spool radius of the deployer, m.
SPOOL_RADIUS = BOOM_LENGTH_PER_TURN / (2.0 * np.pi)

_REFLECTED_ROTOR = XL430_ROTOR_INERTIA * XL430_GEAR_RATIO**2  # kg*m^2 at the output shaft

#: Default armature (reflected rotor inertia on M's diagonal): gimbals in kg*m^2, boom in kg.
#: J_rotor * N^2 for the gimbal motors (direct drive on the joint), and J_rotor * N^2 / r_spool^2
#: for the deployer (a rotary inertia seen through the spool is a mass on the prismatic joint).
DEFAULT_ARMATURE = (
    _REFLECTED_ROTOR,
    _REFLECTED_ROTOR,
    _REFLECTED_ROTOR / SPOOL_RADIUS**2,
)


def _as_triple(name: str, value: Any) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have 3 entries (theta1, theta2, d3), got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class BoomParams:
    """Parameters of the RRP boom. Frozen; make variants with :meth:`replace`.

    Attributes:
        boom_density: linear density lambda of the deployed boom, kg/m. The paper prints 0.12 kg/cm,
            but at 12 kg/m a 1.5 m boom would weigh 18 kg; the authors' code uses 0.12 kg/m.
        ee_mass: end-effector (gripper) mass, kg (paper: 0.1042 kg).
        gravity: gravity magnitude, m/s^2 (see :data:`GRAVITY_PRESETS`; default Earth).
        gravity_dir: unit vector of gravity in the base frame (default -z, the paper's V = m g z_E).
        q_min, q_max: joint ranges (rad, rad, m). d3 in [0.05, 2.0] m: the paper's retracted start is
            5 cm and the issue's default full reach is 2 m. The gimbal ranges are +-pi (theta1) and
            +-pi/2 (theta2), the workspace of the paper's experiments and more.
        qd_max: joint speed limits (rad/s, rad/s, m/s), the safety limits planners respect. Gimbals:
            1.0 rad/s, a safe-operation choice (well below the XL430's 6.4 rad/s no-load speed). Boom: the
            XL430's 61 rpm no-load speed times 0.169 m per turn = 0.17 m/s, the saturation seen on the
            hardware (paper Fig. 10).
        qd_saturation: what the motors can do (rad/s, rad/s, m/s): the speeds at which the XL430s saturate
            in velocity mode, where the ``motor`` plant clips the joint speeds. Gimbals: the no-load
            speed :data:`XL430_NO_LOAD_SPEED` (6.39 rad/s); boom: that speed through the spool radius
            (0.17 m/s, equal to its ``qd_max``).
        armature: reflected rotor inertia added to M's diagonal (kg*m^2, kg*m^2, kg). Zero reproduces
            the paper's M; the default is :data:`DEFAULT_ARMATURE` (XL430 rotor inertia times the
            gear ratio squared, through the spool radius for the boom).
        torque_max: actuator limits of the torque models (N*m, N*m, N): XL430 stall torque 1.5 N*m
            on the gimbals; on the boom the same torque through the 2.7 cm spool radius (55 N).
        bending_moment_max: bending moment at which the boom's root section buckles (kinks), N*m; the
            planner keeps |M_root| below it (beam model in ``reachboom_gym.model.safety``). Default
            2.5 N*m, an order-of-magnitude estimate, not a measurement of ReachBot's boom: a 32 mm steel
            tape measure (the boom class of the prototype) advertised with a 3.4 m standout at about
            0.04 kg/m collapses at its root under lambda g L^2 / 2 = 2.2 N*m; rounded up for the heavier
            0.12 kg/m boom. It also matches what the XL430 shoulders can hold (|M_root| reaches
            sqrt(tau2^2 + tau1^2 / sin^2(pi/4 - theta2)) = 2.1-3 N*m at 1.5 N*m each). Measure yours:
            hold the boom horizontal at length L with tip mass m and extend until it kinks;
            M = (m L + lambda L^2 / 2) g.
    """

    boom_density: float = 0.12
    ee_mass: float = 0.1042
    gravity: float = GRAVITY_PRESETS["earth"]
    gravity_dir: tuple[float, float, float] = (0.0, 0.0, -1.0)
    q_min: tuple[float, float, float] = (-np.pi, -np.pi / 2, 0.05)
    q_max: tuple[float, float, float] = (np.pi, np.pi / 2, 2.0)
    qd_max: tuple[float, float, float] = (1.0, 1.0, XL430_NO_LOAD_SPEED * SPOOL_RADIUS)
    qd_saturation: tuple[float, float, float] = (
        XL430_NO_LOAD_SPEED,
        XL430_NO_LOAD_SPEED,
        XL430_NO_LOAD_SPEED * SPOOL_RADIUS,
    )
    armature: tuple[float, float, float] = field(default=DEFAULT_ARMATURE)
    torque_max: tuple[float, float, float] = (
        XL430_STALL_TORQUE,
        XL430_STALL_TORQUE,
        XL430_STALL_TORQUE / SPOOL_RADIUS,
    )
    bending_moment_max: float = 2.5

    def __post_init__(self) -> None:
        for name in ("boom_density", "ee_mass", "gravity", "bending_moment_max"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if self.ee_mass <= 0 and self.boom_density <= 0:
            raise ValueError("boom_density and ee_mass cannot both be zero (massless boom)")
        gdir = np.asarray(_as_triple("gravity_dir", self.gravity_dir))
        norm = float(np.linalg.norm(gdir))
        if norm == 0.0:
            raise ValueError(f"gravity_dir must be nonzero, got {self.gravity_dir!r}")
        object.__setattr__(self, "gravity_dir", tuple(float(v) for v in gdir / norm))
        for name in ("q_min", "q_max", "qd_max", "qd_saturation", "armature", "torque_max"):
            object.__setattr__(self, name, _as_triple(name, getattr(self, name)))
        lo, hi = np.asarray(self.q_min), np.asarray(self.q_max)
        if np.any(lo >= hi):
            raise ValueError(f"q_min must be below q_max, got q_min={self.q_min}, q_max={self.q_max}")
        if lo[2] <= 0:
            raise ValueError(f"d_min (q_min[2]) must be > 0 m, got {self.q_min[2]!r}")
        for name in ("qd_max", "qd_saturation", "torque_max"):
            if np.any(np.asarray(getattr(self, name)) <= 0):
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if np.any(np.asarray(self.armature) < 0):
            raise ValueError(f"armature must be >= 0, got {self.armature!r}")

    @classmethod
    def with_gravity(cls, preset: str, **kwargs: Any) -> BoomParams:
        """Parameters with gravity set from a preset name (``earth``, ``mars``, ``moon``, ``zero``)."""
        return cls(gravity=gravity_from_name(preset), **kwargs)

    def replace(self, **changes: Any) -> BoomParams:
        """A copy with the given fields changed (validated again)."""
        return replace(self, **changes)

    @property
    def d_min(self) -> float:
        """Shortest boom length, m."""
        return self.q_min[2]

    @property
    def d_max(self) -> float:
        """Longest boom length, m."""
        return self.q_max[2]

    @property
    def gravity_vector(self) -> NDArray[np.float64]:
        """Gravity acceleration vector in the base frame, (3,), m/s^2."""
        return self.gravity * np.asarray(self.gravity_dir)


def gravity_from_name(preset: str) -> float:
    """Gravity magnitude (m/s^2) of a preset name; raises ``ValueError`` naming the accepted ones."""
    try:
        return GRAVITY_PRESETS[preset]
    except (KeyError, TypeError):
        raise ValueError(f"unknown gravity preset {preset!r}; accepted: {sorted(GRAVITY_PRESETS)}") from None
