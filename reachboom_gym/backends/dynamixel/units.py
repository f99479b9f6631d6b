"""Unit conversions between XL430 register units and SI, for the motor shaft (before gearing).

Register units (e-Manual): position 4096 ticks per turn; velocity 0.229 rev/min per unit; load
0.1 % of the stall torque per unit; profile acceleration 214.577 rev/min^2 per unit. SI value =
register value * the constant below.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.backends.dynamixel.control_table import (
    PERCENT_PER_LOAD_UNIT,
    RPM2_PER_ACCEL_UNIT,
    RPM_PER_VELOCITY_UNIT,
    TICKS_PER_TURN,
)

FloatArray = NDArray[np.float64]

#: Shaft angle per position tick, rad.
RAD_PER_TICK = 2.0 * np.pi / TICKS_PER_TURN
#: Shaft speed per velocity unit, rad/s (0.229 rev/min).
RAD_S_PER_VELOCITY_UNIT = RPM_PER_VELOCITY_UNIT * 2.0 * np.pi / 60.0
#: Shaft acceleration per profile-acceleration unit, rad/s^2 (214.577 rev/min^2).
RAD_S2_PER_ACCEL_UNIT = RPM2_PER_ACCEL_UNIT * 2.0 * np.pi / 3600.0


def load_units_to_fraction(units: ArrayLike) -> FloatArray:
    """Present Load units (0.1 %, -1000..1000) as a signed fraction of the stall torque (-1..1)."""
    return np.asarray(units, dtype=float) * PERCENT_PER_LOAD_UNIT / 100.0
