"""The simulator backend: integrates the boom model, batched over any number of plants.

Two plants (``plant=``, see :mod:`reachboom_gym.model.plant`): ``motor`` (default) saturates the joint
speeds at ``params.qd_saturation`` and holds the joints at hard stops; ``ideal`` is the paper's §5 plant
(:func:`reachboom_gym.model.discrete_step`, no cap, no stops).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from reachboom_gym.backends.base import Backend, FloatArray
from reachboom_gym.model import BoomParams, check_model, discrete_step
from reachboom_gym.model.plant import MotorFloats, check_plant, motor_step


class SimBackend(Backend):
    """Simulated boom.

    Args:
        params: boom parameters of the plant.
        model: dynamics model name (``accel``, ``paper``, ``lagrangian``).
        dt: control period, s.
        substeps: RK4 steps per control period.
        num_envs: number of plants stepped together (informational: the state has whatever leading
            shape ``reset`` was given, (6,) for one plant, (num_envs, 6) for a batch).
        plant: ``"motor"`` (speed saturation and hard stops) or ``"ideal"``.

    ``step``'s info: ``{}`` for the ideal plant; for the motor plant ``"contact"`` (int8 (3,) or
    (num_envs, 3): -1/+1 where the lower/upper stop acted during the period, else 0) and, for the torque
    models, ``"qd_demand"`` (float (3,) or (num_envs, 3), rad/s, rad/s, m/s: the joint speeds the ideal
    plant would have reached over the period). ``reset`` of the motor plant clamps the positions into
    the joint range and the speeds to ±qd_saturation and returns that state (the plant cannot be
    elsewhere).
    """

    def __init__(
        self,
        params: BoomParams | None = None,
        model: str = "accel",
        dt: float = 0.1,
        substeps: int = 1,
        num_envs: int = 1,
        plant: str = "motor",
    ) -> None:
        self.params = params or BoomParams()
        self.model = check_model(model)
        self.plant = check_plant(plant)
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.num_envs = int(num_envs)
        self._motor = self.plant == "motor"
        self._floats = MotorFloats(self.params, self.model, self.dt, self.substeps)
        self._state: FloatArray = np.zeros(6)
        # Fast path for one accel plant: the closed-form step in Python floats (same arithmetic as
        # ``discrete_step``, so the result is bit-identical to it).
        self._fast = self.model == "accel"
        self._xl: list[float] = [0.0] * 6
        self._h = 0.5 * self.dt * self.dt
        self._batch: FloatArray | None = None
        self._single = False
        p = self.params
        self._q_lo, self._q_hi = np.asarray(p.q_min), np.asarray(p.q_max)
        self._cap = np.asarray(p.qd_saturation)
        self._cols: tuple[FloatArray, ...] = ()

    @property
    def state(self) -> FloatArray:
        """Current state (6,) or (num_envs, 6) (a copy)."""
        if self._fast:
            return np.array(self._xl)
        if self._batch is not None:
            return self._batch.T.copy()
        return self._state.copy()

    def reset(self, x0: FloatArray) -> FloatArray:
        x = np.array(x0, dtype=float)
        if x.shape[-1:] != (6,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x0 must be finite states (..., 6), got shape {x.shape}")
        if self._motor:
            np.clip(x[..., :3], self._q_lo, self._q_hi, out=x[..., :3])
            np.clip(x[..., 3:], -self._cap, self._cap, out=x[..., 3:])
        self._fast = self.model == "accel" and x.shape == (6,)
        if self._fast:
            self._xl = x.tolist()
        # Batched accel plants: state kept as a (6, N) array (one contiguous row per coordinate).
        self._single = x.shape == (6,)
        if self.model == "accel" and x.ndim == 2:
            self._batch = np.ascontiguousarray(x.T)
            if self._motor and (not self._cols or self._cols[0].shape[1] != x.shape[0]):
                self._set_columns(x.shape[0])
            return x  # a fresh copy of x0, not kept
        self._batch = None
        self._state = x
        return x.copy()

    def _set_columns(self, n: int) -> None:
        """Limits pre-broadcast to (3, n) rows for the batched motor step."""

        def col(v: FloatArray) -> FloatArray:
            return np.ascontiguousarray(np.broadcast_to(v[:, None], (3, n)))

        self._cols = (col(self._cap), col(self._q_lo), col(self._q_hi))

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        if self._fast:
            u0, u1, u2 = u.tolist() if isinstance(u, np.ndarray) else (float(v) for v in u)
            if self._motor:
                xl, contact = self._floats.accel(self._xl, (u0, u1, u2))
                self._xl = xl
                return np.array(xl), {
                    "contact": np.zeros(3, np.int8) if contact is None else np.array(contact, dtype=np.int8)
                }
            q0, q1, q2, v0, v1, v2 = self._xl
            dt, h = self.dt, self._h
            xl = [
                q0 + dt * v0 + h * u0,
                q1 + dt * v1 + h * u1,
                q2 + dt * v2 + h * u2,
                v0 + dt * u0,
                v1 + dt * u1,
                v2 + dt * u2,
            ]
            self._xl = xl
            return np.array(xl), {}
        if self._batch is not None:
            u = np.asarray(u, dtype=float)
            if self._motor:
                return self._step_batch_motor(u)
            return self._step_batch(u), {}
        if self._single:  # one torque plant: discrete_step takes the Python-float path (model.scalar)
            u = np.asarray(u, dtype=float)
            if u.shape != (3,):
                raise ValueError(f"u must have shape (3,), got {u.shape}")
            if self._motor:
                return self._step_single_motor(u)
            x = discrete_step(self._state, u, self.dt, self.params, self.model, self.substeps)
            if not np.all(np.isfinite(x)):
                raise ValueError(f"the simulated state became non-finite: {x.tolist()}")
            self._state = x
            return x.copy(), {}
        if self._motor:
            xm, cm, dm = motor_step(self._state, u, self.dt, self.params, self.model, self.substeps)
            self._state = xm
            return xm.copy(), {"contact": cm, "qd_demand": dm}
        self._state = discrete_step(self._state, u, self.dt, self.params, self.model, self.substeps)
        return self._state.copy(), {}

    def _step_single_motor(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        """One torque-model motor plant: Python floats, or :func:`motor_step` where floats give up."""
        u0, u1, u2 = u.tolist()
        res = self._floats.torque(self._state.tolist(), (u0, u1, u2))
        if res is None:
            x, contact, demand = motor_step(self._state, u, self.dt, self.params, self.model, self.substeps)
        else:
            x, contact, demand = np.array(res[0]), np.array(res[1], dtype=np.int8), np.array(res[2])
        if not np.all(np.isfinite(x)):
            raise ValueError(f"the simulated state became non-finite: {x.tolist()}")
        self._state = x
        return x.copy(), {"contact": contact, "qd_demand": demand}

    def _step_batch(self, u: FloatArray) -> FloatArray:
        """Closed-form accel step of (N, 6) states, bit-identical to ``discrete_step``; returns (N, 6)."""
        x = self._batch
        assert x is not None
        if u.shape != (x.shape[1], 3):
            raise ValueError(f"u must have shape ({x.shape[1]}, 3), got {u.shape}")
        ut = u.T
        out = np.empty_like(x)
        np.multiply(x[3:], self.dt, out=out[:3])
        out[:3] += x[:3]
        out[:3] += self._h * ut
        np.multiply(ut, self.dt, out=out[3:])
        out[3:] += x[3:]
        self._batch = out
        return out.T

    def _step_batch_motor(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        """The motor plant's accel step of (N, 6) states in (6, N) rows; equal to ``motor_step``."""
        x = self._batch
        assert x is not None
        out = self._step_batch(u)  # validates u; self._batch is now the unsaturated step
        xt = self._batch
        assert xt is not None
        cap, lo, hi = self._cols
        q, v = xt[:3], xt[3:]
        n = xt.shape[1]
        # Flat views (rows are contiguous): flat fancy indexing of the few affected entries is faster.
        qf, vf, xf = q.reshape(-1), v.reshape(-1), x.reshape(-1)
        over = np.flatnonzero(np.abs(v) > cap)
        if over.size:  # exact: coast at the cap from the moment it is reached
            c = np.copysign(cap.reshape(-1)[over], vf[over])
            v0 = xf[3 * n + over]
            qf[over] = xf[over] + self.dt * c - (c - v0) ** 2 / (2.0 * u.T.reshape(-1)[over])
            vf[over] = c
        ct = np.zeros((3, n), dtype=np.int8)  # contact rows; handed out as the (N, 3) view
        k = np.flatnonzero((q <= lo) | (q >= hi))
        if k.size:  # at or through a stop: those joints only
            qq, vv, b_lo, b_hi = qf[k], vf[k], lo.reshape(-1)[k], hi.reshape(-1)[k]
            low = qq <= b_lo
            b = np.where(low, b_lo, b_hi)
            into = np.where(low, vv < 0.0, vv > 0.0)
            qf[k] = b
            vf[k] = np.where(into, 0.0, vv)
            acted = (qq != b) | into
            ct.reshape(-1)[k[acted]] = np.where(low[acted], -1, 1)
        contact = ct.T
        return out, {"contact": contact}
