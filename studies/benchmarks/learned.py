"""Learned-policy benchmarks: compute per step of the distilled MLP against SCP-MPC, side by side.

Both policies act on the same recorded MPC closed-loop observations (``ReachBoom-v0``, seeded goals)
through the shared ``predict`` interface, episode by episode in rounds (each policy runs an episode in
turn, so its caches are warm as in a control loop); the ratio row is the median over episodes of the
ratio within the episode, so a load change between episodes hits both sides alike. The MPC
steps are warm (its first, cold step of each episode is excluded and reported separately); the student
is timed on single observations, as a controller would call it. The shipped SB3 models are timed too
(torch with one thread, the fastest setting for these small networks).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from studies.benchmarks import Row, load_avg, median, percentile, row


def _observations(env: object, mpc: object, episodes: int) -> list[list[np.ndarray]]:
    """Observations of MPC closed-loop episodes (one list per episode)."""
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=700_000 + k)  # type: ignore[attr-defined]
        mpc.reset()  # type: ignore[attr-defined]
        ep = [obs]
        done = False
        while not done:
            a, _ = mpc.predict(obs)  # type: ignore[attr-defined]
            obs, _, term, trunc, _ = env.step(a)  # type: ignore[attr-defined]
            done = term or trunc
            ep.append(obs)
        out.append(ep[:-1])
    return out


def _time_policy_on(policy: object, episodes: list[list[np.ndarray]]) -> tuple[list[float], list[float]]:
    """(cold first-step times, warm step times) of ``policy.predict`` over the episodes, s."""
    cold: list[float] = []
    warm: list[float] = []
    for ep in episodes:
        policy.reset()  # type: ignore[attr-defined]
        for i, obs in enumerate(ep):
            t0 = time.perf_counter()
            policy.predict(obs)  # type: ignore[attr-defined]
            (cold if i == 0 else warm).append(time.perf_counter() - t0)
    return cold, warm


def run(budget: str) -> list[Row]:
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small networks: one thread is fastest (and fair to the other suites)
    try:
        return _run(budget)
    finally:
        torch.set_num_threads(threads)


def _run(budget: str) -> list[Row]:
    import gymnasium as gym

    import reachboom_gym  # noqa: F401
    from policies.learned import MODELS_DIR, LearnedPolicy
    from policies.mpc import MPCPolicy

    env = gym.make("ReachBoom-v0")
    mpc = MPCPolicy.from_env(env)
    episodes = _observations(env, mpc, 2 if budget == "small" else 10)
    rows: list[Row] = []
    models = {n: MODELS_DIR / n for n in ("distilled_mpc", "sac", "sac_her", "ppo")}
    shipped = {n: p for n, p in models.items() if Path(p, "config.json").is_file()}
    policies = {n: LearnedPolicy.from_env(env, p) for n, p in shipped.items()}
    mpc_cold: list[float] = []
    mpc_warm: list[float] = []
    learned_times: dict[str, list[float]] = {n: [] for n in policies}
    ratios: dict[str, list[float]] = {n: [] for n in policies}  # per episode: MPC warm / policy
    for _ in range(3 if budget == "small" else 5):  # rounds; within each, episode by episode
        for ep in episodes:  # every policy runs the episode in turn: a load change hits all alike
            c, w = _time_policy_on(mpc, [ep])
            mpc_cold += c
            mpc_warm += w
            t_ep = median(w)
            for n, pol in policies.items():
                c, w = _time_policy_on(pol, [ep])
                learned_times[n] += c + w
                ratios[n].append(t_ep / median(c + w))
    t_mpc = median(mpc_warm)
    facts = {"load_avg_1min": load_avg()}
    rows.append(row("learned", "SCP-MPC step (warm), predict", t_mpc * 1e3, "ms", "", None, **facts))
    t_cold = median(mpc_cold)
    rows.append(row("learned", "SCP-MPC step (cold first step), predict", t_cold * 1e3, "ms", "", None))
    for n, ts in learned_times.items():
        t = median(ts)
        name = f"{n} step, predict (p99 {percentile(ts, 99) * 1e6:.0f} us)"
        rows.append(row("learned", name, t * 1e6, "us", "", None))
        ratio = median(ratios[n])  # the median over episodes of the same-episode ratio
        target = ">= 100x" if n == "distilled_mpc" else ""
        ok = (ratio >= 100.0) if n == "distilled_mpc" else None
        spread = {"ratio_p10": percentile(ratios[n], 10), "ratio_p90": percentile(ratios[n], 90)}
        rows.append(row("learned", f"{n}: MPC warm step / {n} step", ratio, "x", target, ok, **spread))
    env.close()
    return rows
