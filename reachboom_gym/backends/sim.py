"""The simulator backend: integrates the boom model with RK4, batched over any number of plants."""

from __future__ import annotations

from typing import Any

import numpy as np

from reachboom_gym.backends.base import Backend, FloatArray
from reachboom_gym.model import BoomParams, check_model, discrete_step


class SimBackend(Backend):
    """Simulated boom.

    Args:
        params: boom parameters of the plant.
        model: dynamics model name (``accel``, ``paper``, ``lagrangian``).
        dt: control period, s.
        substeps: RK4 steps per control period.
        num_envs: number of plants stepped together (informational: the state has whatever leading
            shape ``reset`` was given, (6,) for one plant, (num_envs, 6) for a batch).
    """

    def __init__(
        self,
        params: BoomParams | None = None,
        model: str = "accel",
        dt: float = 0.1,
        substeps: int = 1,
        num_envs: int = 1,
    ) -> None:
        self.params = params or BoomParams()
        self.model = check_model(model)
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.num_envs = int(num_envs)
        self._state: FloatArray = np.zeros(6)
        # Fast path for one accel plant: the closed-form step in Python floats (same arithmetic as
        # ``discrete_step``, so the result is bit-identical to it).
        self._fast = self.model == "accel"
        self._xl: list[float] = [0.0] * 6
        self._h = 0.5 * self.dt * self.dt
        self._batch: FloatArray | None = None
        self._single = False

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
        self._fast = self.model == "accel" and x.shape == (6,)
        if self._fast:
            self._xl = x.tolist()
        # Batched accel plants: state kept as a (6, N) array (one contiguous row per coordinate).
        self._single = x.shape == (6,)
        if self.model == "accel" and x.ndim == 2:
            self._batch = np.ascontiguousarray(x.T)
            return x  # a fresh copy of x0, not kept
        self._batch = None
        self._state = x
        return x.copy()

    def step(self, u: FloatArray) -> tuple[FloatArray, dict[str, Any]]:
        if self._fast:
            u0, u1, u2 = u.tolist() if isinstance(u, np.ndarray) else (float(v) for v in u)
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
            return self._step_batch(np.asarray(u, dtype=float)), {}
        if self._single:  # one torque plant: discrete_step takes the Python-float path (model.scalar)
            u = np.asarray(u, dtype=float)
            if u.shape != (3,):
                raise ValueError(f"u must have shape (3,), got {u.shape}")
            x = discrete_step(self._state, u, self.dt, self.params, self.model, self.substeps)
            if not np.all(np.isfinite(x)):
                raise ValueError(f"the simulated state became non-finite: {x.tolist()}")
            self._state = x
            return x.copy(), {}
        self._state = discrete_step(self._state, u, self.dt, self.params, self.model, self.substeps)
        return self._state.copy(), {}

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
