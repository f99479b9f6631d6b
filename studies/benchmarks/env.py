"""Env benchmarks: steps/s of ReachBoom-v0 (single, through ``gym.make``) and of the native vector env.

Each is measured side by side with a Gymnasium reference in the same run (Pendulum-v1 for the single
env, CartPole-v1's native vector env for the vector env), interleaved in rounds; each env's best round is
reported (the machine may be shared, and the best round is the least disturbed), with the ratio. Actions
are random samples of the action space drawn beforehand; episodes reset as they end (autoreset in the
vector envs), so reset cost is included.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import reachboom_gym  # noqa: F401  (registers the envs)
from studies.benchmarks import Row, row

SINGLE_TARGET = 80_000.0
VECTOR_TARGET = 6_000_000.0
#: The vector env against CartPole-v1's native vector env in the same run (issue 20).
VECTOR_RATIO_TARGET = 0.45
NUM_ENVS = 1024


def _single_runner(env_id: str, steps: int) -> Callable[[], tuple[float, int]]:
    """A function that runs ``steps`` steps of ``gym.make(env_id)`` and returns (seconds, episodes)."""
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1000)]

    def run() -> tuple[float, int]:
        episodes = 0
        step, reset = env.step, env.reset
        t0 = time.perf_counter()
        for i in range(steps):
            _, _, terminated, truncated, _ = step(actions[i % 1000])
            if terminated or truncated:
                reset()
                episodes += 1
        return time.perf_counter() - t0, episodes

    return run


def _vector_runner(env_id: str, steps: int, **kwargs: Any) -> Callable[[], tuple[float, int]]:
    """A function that runs ``steps`` steps of the native vector env and returns (seconds, episodes)."""
    env = gym.make_vec(env_id, num_envs=NUM_ENVS, vectorization_mode="vector_entry_point", **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(64)]

    def run() -> tuple[float, int]:
        episodes = 0
        step = env.step
        t0 = time.perf_counter()
        for i in range(steps):
            _, _, terminated, truncated, _ = step(actions[i % 64])
            episodes += int(np.count_nonzero(terminated | truncated))
        return time.perf_counter() - t0, episodes

    return run


def _best_rates(
    runners: dict[str, Callable[[], tuple[float, int]]], steps: int, rounds: int
) -> dict[str, Any]:
    """Interleave ``rounds`` runs of every runner; best steps/s and total episodes per runner."""
    best = dict.fromkeys(runners, 0.0)
    episodes = dict.fromkeys(runners, 0)
    for _ in range(rounds):
        for name, run in runners.items():
            seconds, eps = run()
            best[name] = max(best[name], steps / seconds)
            episodes[name] += eps
    return {"rate": best, "episodes": episodes}


def run(budget: str) -> list[Row]:
    """The env suite's rows (see :mod:`studies.benchmarks`)."""
    small = budget == "small"
    rows: list[Row] = []

    steps, rounds = (5_000, 3) if small else (20_000, 12)
    res = _best_rates(
        {
            "ReachBoom-v0": _single_runner("ReachBoom-v0", steps),
            "Pendulum-v1": _single_runner("Pendulum-v1", steps),
        },
        steps,
        rounds,
    )
    ours, ref = res["rate"]["ReachBoom-v0"], res["rate"]["Pendulum-v1"]
    mean_len = steps * rounds / max(1, res["episodes"]["ReachBoom-v0"])
    rows.append(
        row(
            "env",
            "ReachBoom-v0 single via gym.make, random actions",
            ours,
            "steps/s",
            ">= 80,000",
            ours >= SINGLE_TARGET,
            mean_episode_steps=mean_len,
        )
    )
    rows.append(row("env", "Pendulum-v1 single via gym.make (same run)", ref, "steps/s"))
    rows.append(row("env", "ratio ReachBoom-v0 / Pendulum-v1", ours / ref, "x"))

    vsteps, vrounds = (60, 3) if small else (150, 12)
    runners = {
        "ReachBoom-v0": _vector_runner("ReachBoom-v0", vsteps),
        "CartPole-v1": _vector_runner("CartPole-v1", vsteps),
    }
    res = _best_rates(runners, vsteps, vrounds)
    ours, ref = res["rate"]["ReachBoom-v0"] * NUM_ENVS, res["rate"]["CartPole-v1"] * NUM_ENVS
    resets = res["episodes"]["ReachBoom-v0"] / (vsteps * vrounds)
    rows.append(
        row(
            "env",
            f"ReachBoom-v0 vector env x{NUM_ENVS}, random actions",
            ours,
            "env-steps/s",
            ">= 6,000,000",
            ours >= VECTOR_TARGET,
            resets_per_step=resets,
        )
    )
    rows.append(row("env", f"CartPole-v1 native vector env x{NUM_ENVS} (same run)", ref, "env-steps/s"))
    ratio = ours / ref
    rows.append(
        row(
            "env",
            "ratio ReachBoom vector / CartPole vector",
            ratio,
            "x",
            f">= {VECTOR_RATIO_TARGET:g}",
            ratio >= VECTOR_RATIO_TARGET,
        )
    )
    return rows
