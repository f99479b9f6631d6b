"""Pure-numpy physics of the RRP boom: parameters, kinematics, dynamics, discretization.

Imports no gymnasium, cvxpy or torch. Every function is batched over leading axes and uses SI units.
"""

from reachboom_gym.model.discretize import (
    accel_matrices,
    closed_loop_rollout,
    discrete_step,
    linearize,
    rollout,
)
from reachboom_gym.model.dynamics import (
    DYNAMICS_MODELS,
    TORQUE_MODELS,
    check_model,
    coriolis,
    dynamics,
    dynamics_jacobians,
    gravity_torque,
    kinetic_energy,
    mass_diagonal,
    mass_matrix,
    potential_energy,
    total_energy,
)
from reachboom_gym.model.kinematics import (
    Z1,
    Z2,
    angular_jacobian,
    boom_direction,
    forward_kinematics,
    frame_transforms,
    inverse_kinematics,
    jacobian,
    rotation,
)
from reachboom_gym.model.params import GRAVITY_PRESETS, BoomParams, gravity_from_name

__all__ = [
    "DYNAMICS_MODELS",
    "GRAVITY_PRESETS",
    "TORQUE_MODELS",
    "Z1",
    "Z2",
    "BoomParams",
    "accel_matrices",
    "angular_jacobian",
    "boom_direction",
    "check_model",
    "closed_loop_rollout",
    "coriolis",
    "discrete_step",
    "dynamics",
    "dynamics_jacobians",
    "forward_kinematics",
    "frame_transforms",
    "gravity_from_name",
    "gravity_torque",
    "inverse_kinematics",
    "jacobian",
    "kinetic_energy",
    "linearize",
    "mass_diagonal",
    "mass_matrix",
    "potential_energy",
    "rollout",
    "rotation",
    "total_energy",
]
