"""Model benchmarks: RK4 steps of ``accel`` and the 100-step linearization of ``lagrangian``."""

from __future__ import annotations

import numpy as np

from reachboom_gym.model import BoomParams, discrete_step, linearize
from studies.benchmarks import Row, median, row, time_call


def run(budget: str) -> list[Row]:
    rep = 30 if budget == "small" else 300
    params = BoomParams.with_gravity("mars")
    rng = np.random.default_rng(0)
    rows: list[Row] = []
    x1, u1 = np.array([0.1, 0.2, 0.5, 0.0, 0.0, 0.1]), np.array([0.01, 0.02, 0.1])
    t = median(time_call(lambda: discrete_step(x1, u1, 0.1, params, "accel"), rep * 10))
    rows.append(row("model", "RK4 step accel, 1 state", t * 1e6, "us", "<= 20 us", t <= 20e-6))
    xb = np.tile(x1, (1024, 1)) + 0.01 * rng.normal(size=(1024, 6))
    ub = np.tile(u1, (1024, 1))
    t = median(time_call(lambda: discrete_step(xb, ub, 0.1, params, "accel"), rep * 10))
    rows.append(row("model", "RK4 step accel, 1024 states", t * 1e3, "ms", "<= 1 ms", t <= 1e-3))
    xs = np.column_stack(
        (
            rng.uniform(-1, 1, 100),
            rng.uniform(-1, 0.6, 100),
            rng.uniform(0.1, 1.8, 100),
            rng.normal(size=(100, 3)),
        )
    )
    us = rng.normal(size=(100, 3))
    for sub in (1, 2, 4):

        def lin(s: int = sub) -> object:
            return linearize(xs, us, 0.1, params, "lagrangian", s)

        t = median(time_call(lin, rep))
        target = "<= 2 ms" if sub == 1 else ""
        rows.append(
            row(
                "model",
                f"linearize lagrangian N=100, {sub} RK4 substep(s)",
                t * 1e3,
                "ms",
                target,
                (t <= 2e-3) if sub == 1 else None,
            )
        )
    return rows
