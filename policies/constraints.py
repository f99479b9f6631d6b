"""Extra nonlinear stage constraints for the SCP planner (g(x, u) <= 0 is safe).

Each follows the planner's :class:`~policies.scp.StageConstraint` protocol: ``evaluate(xs, us)`` takes
the states (N + 1, 6) and inputs (N + 1, 3) of a trajectory (the last input repeated) and returns the
values g (N + 1, m) and their Jacobians dg/dx (N + 1, m, 6), dg/du (N + 1, m, 3). The planner
linearizes them about each iterate, g(x, u) ~ g_k + G_x (x - x_k) + G_u (u - u_k) <= 0, exactly like
the dynamics, and reports the largest g per constraint name over the trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from policies.scp.config import StageConstraint
from reachboom_gym.model import TORQUE_MODELS, BoomParams, check_model
from reachboom_gym.model.safety import bending_moment_jacobians
from reachboom_gym.model.scalar import bending_row_scalar

FloatArray = NDArray[np.float64]
__all__ = ["BendingMomentConstraint", "StageConstraint"]
#: At most this many new rows are evaluated one by one in Python floats (see ``_moment_jacobians``).
_SCALAR_ROWS = 4


def _check_traj(xs: FloatArray, us: FloatArray) -> tuple[FloatArray, FloatArray]:
    xs = np.asarray(xs, dtype=float)
    us = np.asarray(us, dtype=float)
    if xs.ndim != 2 or xs.shape[1] != 6 or us.shape != (xs.shape[0], 3):
        raise ValueError(f"evaluate needs xs (N+1, 6) and us (N+1, 3), got {xs.shape} and {us.shape}")
    return xs, us


@dataclass(frozen=True)
class BendingMomentConstraint:
    """Boom-root bending moment below the buckling moment: g = |M_root(x, u)| - M_max <= 0, N*m.

    M_root is the moment of the deployed boom's inertial and gravity loads about its root (uniform rod
    plus tip mass, see :mod:`reachboom_gym.model.safety`); the joint accelerations it needs come from
    the planner's dynamics model, so the constraint depends on the input through qdd = f(x, u).

    Attributes:
        params: boom parameters (mass distribution, gravity).
        model: dynamics model name that maps (x, u) to qdd (``paper``, ``lagrangian`` or ``accel``).
        moment_max: buckling moment M_max, N*m; ``None`` takes ``params.bending_moment_max``.
        name: key of this constraint in the planner's ``constraint_max`` report.
    """

    params: BoomParams
    model: str = "lagrangian"
    moment_max: float | None = None
    name: str = "bending_moment"
    _memo: dict[str, FloatArray] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_model(self.model)
        if self.moment_max is not None and not (np.isfinite(self.moment_max) and self.moment_max > 0):
            raise ValueError(f"moment_max must be a finite moment > 0 N*m (or None), got {self.moment_max!r}")

    @property
    def limit(self) -> float:
        """The buckling moment in use, N*m."""
        return float(self.params.bending_moment_max if self.moment_max is None else self.moment_max)

    def evaluate(self, xs: FloatArray, us: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """g = |M_root| - M_max (N+1, 1) in N*m and its Jacobians (N+1, 1, 6), (N+1, 1, 3)."""
        xs, us = _check_traj(xs, us)
        m, gx, gu = self._moment_jacobians(xs, us)
        return (m - self.limit)[:, None], gx[:, None, :], gu[:, None, :]

    def _moment_jacobians(self, xs: FloatArray, us: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """|M_root| (K,), d/dx (K, 6), d/du (K, 3), reusing rows equal to the previous call's.

        The evaluation is pointwise, so a row (x_k, u_k) equal to a row of the previous call has the
        same value. An MPC step evaluates the previous plan shifted by one step (row k of the new
        trajectory is row k + 1 of the last, only the measured first state is new), and an SCP
        iteration re-evaluates its accepted iterate: those rows are taken from the previous call. A few
        new rows (the MPC's one) are evaluated in Python floats
        (:func:`reachboom_gym.model.scalar.bending_row_scalar`, equal to the batched path to
        round-off), where numpy's per-call overhead would cost as much as the whole trajectory.
        """
        rows = np.concatenate((xs, us), axis=1)
        memo = self._memo
        prev = memo.get("rows")
        if prev is None or prev.shape != rows.shape:
            out = bending_moment_jacobians(xs, us, self.params, self.model)
        else:
            k = rows.shape[0]
            for cand in (np.minimum(np.arange(k) + 1, k - 1), np.arange(k)):  # shifted, same
                same = np.all(rows == prev[cand], axis=1)
                if np.count_nonzero(same) > k // 2:
                    break
            else:
                same[:] = False
            if np.all(same):
                out = (memo["m"][cand], memo["gx"][cand], memo["gu"][cand])
            elif not np.any(same):
                out = bending_moment_jacobians(xs, us, self.params, self.model)
            else:
                new = ~same
                m, gx, gu = memo["m"][cand], memo["gx"][cand], memo["gu"][cand]
                idx = np.flatnonzero(new)
                if idx.size <= _SCALAR_ROWS and self.model in TORQUE_MODELS:
                    idx = self._scalar_rows(xs, us, idx, m, gx, gu)  # the rows it could not do
                if idx.size:
                    m[idx], gx[idx], gu[idx] = bending_moment_jacobians(
                        xs[idx], us[idx], self.params, self.model
                    )
                out = (m, gx, gu)
        memo.update(rows=rows, m=out[0], gx=out[1], gu=out[2])
        return out[0].copy(), out[1].copy(), out[2].copy()  # the memo stays private

    def _scalar_rows(
        self,
        xs: FloatArray,
        us: FloatArray,
        idx: NDArray[np.intp],
        m: FloatArray,
        gx: FloatArray,
        gu: FloatArray,
    ) -> NDArray[np.intp]:
        """Evaluate rows ``idx`` one by one in Python floats (into m, gx, gu); returns the rows left."""
        left = []
        for i in idx.tolist():
            r = bending_row_scalar(xs[i].tolist(), us[i].tolist(), self.params, self.model)
            if r is None:
                left.append(i)
            else:
                m[i], gx[i], gu[i] = r
        return np.asarray(left, dtype=np.intp)
