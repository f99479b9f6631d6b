"""Model benchmarks: RK4 steps of ``accel`` and, at ``ReachBoomTorque-v0``'s own discretization (12 RK4
substeps per 0.1 s, what its plant and ``SCPPlanner.from_env`` use), the ``lagrangian`` step, the
closed-loop rollout of a 100-step plan and the 100-step linearization; the 1-substep linearization is
kept beside it (its target predates the env's 12 substeps)."""

from __future__ import annotations

import numpy as np

from reachboom_gym.envs.task import default_substeps
from reachboom_gym.model import BoomParams, closed_loop_rollout, discrete_step, linearize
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
    sub = default_substeps("lagrangian", 0.1)
    x6, u3 = xs[0], us[0]
    t = median(time_call(lambda: discrete_step(x6, u3, 0.1, params, "lagrangian", sub), rep * 3))
    name = f"RK4 step lagrangian, 1 state, env's {sub} substeps (plant step)"
    rows.append(row("model", name, t * 1e6, "us"))
    gains = np.zeros((100, 3, 6))
    gains[:, :, :3] = -np.eye(3)
    umax = np.asarray(params.torque_max)
    xr = np.vstack((xs, xs[-1:]))

    def closed() -> object:
        return closed_loop_rollout(xs[0], xr, 0.1 * us, gains, umax, 0.1, params, "lagrangian", sub)

    t = median(time_call(closed, rep))
    rows.append(row("model", f"closed-loop rollout lagrangian N=100, env's {sub} substeps", t * 1e3, "ms"))
    for s in (1, sub):

        def lin(s: int = s) -> object:
            return linearize(xs, us, 0.1, params, "lagrangian", s)

        t = median(time_call(lin, rep))
        label = f"env's {s} RK4 substeps" if s == sub else "1 RK4 substep (coarser than the env)"
        rows.append(
            row(
                "model",
                f"linearize lagrangian N=100, {label}",
                t * 1e3,
                "ms",
                "<= 2 ms" if s == 1 else "",
                (t <= 2e-3) if s == 1 else None,
            )
        )
    return rows
