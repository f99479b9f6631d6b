"""Closed-loop torque SCP-MPC on ``ReachBoomTorque-v0`` (issue 6): success and safety per gravity preset.

Each episode: ``gym.make("ReachBoomTorque-v0", gravity=g)``, ``reset(seed=s)`` (the retracted start and
a seeded holdable goal), :class:`policies.mpc.MPCPolicy` with the bending-moment constraint, up to the
env's 200 steps (20 s). Reported per preset: the share of episodes that end at the goal with no limit
exceeded (applied torque, plant joint speed, root bending moment of the applied input), the worst
excess of each limit over all episodes (<= 0 is safe; torque and speed relative to the limit, bending in
N*m), and the median cold-plan time. Seeds 0..19 at the full budget, seed 0 in CI. The full budget
also writes ``docs/results/torque_mpc.{md,json,png}`` (``REACHBOOM_RESULTS`` overrides the folder).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from reachboom_gym.plotting import save_figure
from studies.benchmarks import Row, median, row
from studies.report import Column, markdown_table

#: Gravity presets of the closed-loop suite.
PRESETS: tuple[str, ...] = ("earth", "mars", "moon", "zero")
#: Relative tolerance on the plant's joint speed (float32 observations and the RK4 plant).
SPEED_TOL = 1e-5


def episode(gravity: str, seed: int, max_steps: int = 200, **overrides: Any) -> dict[str, Any]:
    """One torque-MPC episode; returns success, steps, final distance (m) and the worst limit excesses.

    ``overrides``: :meth:`MPCPolicy.from_env` arguments (e.g. ``feedback_rollout=True``, the planner's
    single shooting, docs/scp_design.md).

    Keys: ``success`` (bool, the env's), ``steps``, ``distance`` (m), ``action`` (max |u|/u_max - 1 of
    the applied input), ``speed`` (max |qd|/qd_max - 1 of the plant), ``bending`` (max root bending
    moment minus the limit, N*m), ``cold_time`` (s, the first step's plan), ``fallbacks`` (steps on a
    fallback).
    """
    import gymnasium as gym

    import reachboom_gym.envs  # noqa: F401  (registers the envs)
    from policies.constraints import BendingMomentConstraint
    from policies.mpc import MPCPolicy
    from reachboom_gym.model.safety import bending_moment

    env = gym.make("ReachBoomTorque-v0", gravity=gravity)
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    pol = MPCPolicy.from_env(
        env, constraints=(BendingMomentConstraint(cfg.params, cfg.dynamics),), **overrides
    )
    obs, info = env.reset(seed=seed)
    out: dict[str, Any] = {"action": -np.inf, "speed": -np.inf, "bending": -np.inf, "fallbacks": 0}
    success, steps, cold_time = False, 0, float("nan")
    for k in range(max_steps):
        t0 = time.perf_counter()
        act, _ = pol.predict(obs)
        if k == 0:
            cold_time = time.perf_counter() - t0
        out["fallbacks"] += pol.last_info.get("fallback") is not None
        x = np.asarray(obs[:6], dtype=float)
        m = float(bending_moment(x[None], np.asarray(act, dtype=float)[None], cfg.params)[0])
        out["bending"] = max(out["bending"], m - cfg.params.bending_moment_max)
        obs, _, term, trunc, info = env.step(act)
        cons = info["constraints"]
        out["action"] = max(out["action"], max(v for n, v in cons.items() if n.startswith("action")))
        out["speed"] = max(out["speed"], max(v for n, v in cons.items() if n.startswith("speed")))
        steps = k + 1
        if term or trunc:
            success = bool(info["is_success"])
            break
    env.close()
    return {
        **out,
        "success": success,
        "steps": steps,
        "distance": float(info["distance"]),
        "cold_time": cold_time,
    }


def safe_success(ep: dict[str, Any]) -> bool:
    """At the goal with every limit kept (torque, speed within :data:`SPEED_TOL`, bending)."""
    return bool(ep["success"] and ep["action"] <= 1e-9 and ep["speed"] <= SPEED_TOL and ep["bending"] <= 1e-6)


def run(budget: str) -> list[Row]:
    """Rows: per preset, the safe-success rate, worst excesses and median cold-plan time."""
    from tqdm import tqdm

    seeds = range(1 if budget == "small" else 20)
    rows: list[Row] = []
    episodes: dict[str, list[dict[str, Any]]] = {}
    for g in PRESETS:
        eps = [episode(g, s) for s in tqdm(seeds, desc=f"torque MPC {g}", leave=False)]
        episodes[g] = eps
        rate = 100.0 * sum(safe_success(e) for e in eps) / len(eps)
        rows.append(
            row(
                "torque_mpc",
                f"torque MPC reaches goal within limits, {g} ({len(eps)} seeds)",
                rate,
                "%",
                "100 %",
                rate == 100.0,
                worst_torque=max(e["action"] for e in eps),
                worst_speed=max(e["speed"] for e in eps),
                worst_bending_Nm=max(e["bending"] for e in eps),
                median_steps=median([float(e["steps"]) for e in eps]),
                failures=[s for s, e in zip(seeds, eps, strict=True) if not safe_success(e)],
            )
        )
        rows.append(
            row(
                "torque_mpc",
                f"torque MPC cold plan from the retracted start, {g} (median)",
                1e3 * median([e["cold_time"] for e in eps]),
                "ms",
            )
        )
    if budget != "small":
        write_results(episodes, Path(os.environ.get("REACHBOOM_RESULTS", "docs/results")))
    return rows


def preset_rows(episodes: dict[str, list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """One row per gravity preset of ``torque_mpc.json`` (preset -> episode records): the safe-success
    count, steps to goal, the worst final error (m) and excesses, the median cold-plan time (s)."""
    out = []
    for g, eps in episodes.items():
        steps = [float(e["steps"]) for e in eps]
        out.append({
            "gravity": g, "episodes": len(eps), "safe_successes": sum(safe_success(e) for e in eps),
            "steps_median": median(steps), "steps_max": max(steps),
            "final_error_max": max(e["distance"] for e in eps),
            "torque_excess": max(e["action"] for e in eps), "speed_excess": max(e["speed"] for e in eps),
            "bending_excess": max(e["bending"] for e in eps),
            "cold_time_median": median([e["cold_time"] for e in eps]),
        })  # fmt: skip
    return out


def _safe_share(r: Mapping[str, Any]) -> str:
    return f"{r['safe_successes']} ({100 * r['safe_successes'] / r['episodes']:.0f} %)"


PRESET_COLUMNS: list[Column] = [
    ("gravity", "gravity"), ("episodes", "episodes"),
    ("at goal within limits", _safe_share),
    ("steps to goal med / max", lambda r: f"{r['steps_median']:.0f} / {r['steps_max']:.0f}"),
    ("final error max (mm)", "final_error_max", lambda v: f"{1e3 * v:.1f}"),
    ("torque excess", "torque_excess", ".3g"), ("speed excess", "speed_excess", ".3g"),
    ("bending excess (N*m)", "bending_excess", ".3g"),
    ("cold plan med (ms)", "cold_time_median", lambda v: f"{1e3 * v:.0f}"),
]  # fmt: skip


def render(episodes: dict[str, list[dict[str, Any]]]) -> str:
    """``torque_mpc.md`` from the contents of ``torque_mpc.json``."""
    n = len(next(iter(episodes.values())))
    intro = (
        "Closed-loop torque SCP-MPC on `ReachBoomTorque-v0` (RTI, bending-moment constraint on), reset "
        f"seeds 0..{n - 1} per gravity preset: retracted start, seeded holdable goal, 200 steps of 0.1 s. "
        "Generated by `python scripts/benchmark.py --suites torque_mpc`. Excesses are the worst over all "
        "episodes (<= 0 safe): applied torque and plant joint speed relative to their limits, root bending "
        "moment in N*m above the buckling moment."
    )
    return "\n".join([intro, "", *markdown_table(preset_rows(episodes), PRESET_COLUMNS)]) + "\n"


def rerender(out: Path) -> None:
    """Rewrite ``out/torque_mpc.md`` from ``out/torque_mpc.json`` (nothing re-run)."""
    (out / "torque_mpc.md").write_text(render(json.loads((out / "torque_mpc.json").read_text())))


def write_results(episodes: dict[str, list[dict[str, Any]]], out: Path) -> None:
    """``torque_mpc.json`` (every episode), ``torque_mpc.md`` (:func:`render`) and ``torque_mpc.png``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "torque_mpc.json").write_text(json.dumps(episodes, indent=1, default=float) + "\n")
    (out / "torque_mpc.md").write_text(render(episodes))
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for g, eps in episodes.items():
        axes[0].plot([e["steps"] * 0.1 for e in eps], "o-", label=g, ms=3)
        axes[1].plot([1e3 * e["distance"] for e in eps], "o-", label=g, ms=3)
    axes[0].set(xlabel="reset seed", ylabel="time to goal (s)", title="torque MPC: time to goal")
    axes[1].set(xlabel="reset seed", ylabel="final tip error (mm)", title="final error (goal tol 30 mm)")
    axes[1].axhline(30.0, color="k", lw=0.8, ls="--")
    axes[0].legend(fontsize=8)
    save_figure(fig, out / "torque_mpc.png")
