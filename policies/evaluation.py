"""Evaluation harness: run any policies on any ReachBoom env over a seeded suite of start/goal pairs.

>>> from policies.evaluation import evaluate, random_suite            # doctest: +SKIP
>>> report = evaluate({"pd": "pd", "mpc": "mpc"}, "ReachBoom-v0", suite=random_suite(20))
>>> report.write("docs/results/evaluation.json", "docs/results/evaluation.md")

A policy is given as an object with SB3's ``predict``, a registered name (:mod:`policies.registry`) or a
factory ``f(env) -> policy``. The env is an id (with ``env_kwargs``) or a factory ``f() -> env``. A
suite is a list of :class:`Episode` (a reset seed and reset options). Per policy the report gives:
success rate, final end-effector error (m), time to goal (s, successful episodes), control effort
sum u^T R u of the applied actions, peak |u| per joint of the requested actions, actuator-limit
violations (steps whose requested action was beyond the limit, i.e. clipped by the env), constraint
violation steps (:func:`count_violations` on the plant's true state: applied action beyond its limit,
joint range left or a stop touched, joint speed beyond ``qd_max``, and for the accel model a command
asking a joint for more than its speed limit), and compute time per ``predict`` call (median and p99,
ms).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from policies.base import observation_array
from reachboom_gym.config import PAPER_REACH_GOAL, PAPER_REACH_INIT, split_observation

FloatArray = NDArray[np.float64]
PolicySpec = Any  # object with .predict, registered name, or factory(env) -> policy
EnvSpec = str | Callable[[], gym.Env]


@dataclass(frozen=True)
class Episode:
    """One evaluation episode: the reset seed and reset options (``init``/``goal`` xyz m, or ``_q``)."""

    seed: int
    options: dict[str, Any] | None = None


def random_suite(n: int, seed: int = 0) -> list[Episode]:
    """``n`` episodes with seeds seed..seed+n-1; the env samples each goal from its seeded region."""
    if int(n) != n or n < 1:
        raise ValueError(f"suite size must be an integer >= 1, got {n!r}")
    return [Episode(int(seed) + i) for i in range(int(n))]


def paper_reach_suite() -> list[Episode]:
    """The paper's reach task: start [0, 0, 0.05] m, goal [0.5, 0.5, 1.5] m."""
    return [Episode(0, {"init": list(PAPER_REACH_INIT), "goal": list(PAPER_REACH_GOAL)})]


@dataclass
class EpisodeRecord:
    """What happened in one episode (trajectories only if asked for).

    Attributes:
        policy, seed: which run.
        success: the env reported ``is_success``.
        steps: steps taken.
        time_to_goal: s until the first success (NaN if none).
        final_error: |p_ee - p_goal| at the end, m.
        effort: sum of u^T R u of the applied actions.
        peak_u: max |requested u| per joint (3,).
        limit_violations: steps whose requested action exceeded the actuator limit.
        constraint_violations: steps beyond a limit on the true state (:func:`count_violations`).
        compute_times: wall time of each ``predict`` call, s.
        states: (T+1, 6) [q, qd]; p_ee: (T+1, 3) m; requested, applied: (T, 3); goal: (3,) m.
        policy_info: per-step ``policy.last_info`` if the policy has one (e.g. MPC fallbacks).
    """

    policy: str
    seed: int
    success: bool
    steps: int
    time_to_goal: float
    final_error: float
    effort: float
    peak_u: list[float]
    limit_violations: int
    constraint_violations: int
    compute_times: list[float] = field(repr=False)
    states: FloatArray | None = field(default=None, repr=False)
    p_ee: FloatArray | None = field(default=None, repr=False)
    requested: FloatArray | None = field(default=None, repr=False)
    applied: FloatArray | None = field(default=None, repr=False)
    goal: FloatArray | None = field(default=None, repr=False)
    policy_info: list[dict[str, Any]] | None = field(default=None, repr=False)


def _resolve_policy(spec: PolicySpec, env: gym.Env) -> Any:
    if hasattr(spec, "predict"):
        return spec
    if isinstance(spec, str):
        from policies.registry import make_policy

        return make_policy(spec, env)
    if callable(spec):
        return spec(env)
    raise ValueError(f"a policy must have .predict, be a registered name or a factory(env), got {spec!r}")


def _make_env(env: EnvSpec, env_kwargs: Mapping[str, Any] | None) -> gym.Env:
    if isinstance(env, str):
        import reachboom_gym  # noqa: F401  (registers the envs)

        return gym.make(env, **dict(env_kwargs or {}))
    if callable(env):
        if env_kwargs:
            raise ValueError("env_kwargs are only used with an env id; put them in the factory instead")
        return env()
    raise ValueError(f"env must be an id or a factory returning an env, got {env!r}")


def run_episode(
    env: gym.Env,
    policy: Any,
    episode: Episode,
    name: str = "policy",
    keep_trajectory: bool = False,
    continue_after_success: bool = False,
    max_steps: int | None = None,
) -> EpisodeRecord:
    """Run ``policy`` for one episode of ``env``.

    Args:
        env: a ReachBoom env; ``ReachBoomGoal-v0``'s Dict observations are passed to the policy as they
            are (the policies here accept them, see :func:`policies.base.observation_array`).
        policy: anything with SB3's ``predict`` (``reset()`` is called first if it has one).
        episode: the reset seed and options.
        name: the policy's name in the record.
        keep_trajectory: keep states, path and actions.
        continue_after_success: keep stepping after a success termination (the env allows it), e.g.
            to plot a whole planning horizon; stops at truncation, out-of-range or ``max_steps``.
        max_steps: stop after this many steps (None: the env's own end).
    """
    if max_steps is not None and (int(max_steps) != max_steps or max_steps < 1):
        raise ValueError(f"max_steps must be an integer >= 1 or None, got {max_steps!r}")
    obs, info = env.reset(seed=episode.seed, options=episode.options)
    if hasattr(policy, "reset"):
        policy.reset()
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    dt, r_diag = float(cfg.dt), np.asarray(cfg.R, dtype=float)
    o = split_observation(observation_array(obs))
    states, p_ee = [np.r_[o["q"], o["qd"]]], [np.asarray(info["p_ee"], float)]
    true, contacts = [_true_state(env, states[0])], []
    req: list[FloatArray] = []
    app: list[FloatArray] = []
    times: list[float] = []
    pinfo: list[dict[str, Any]] = []
    success, t_goal, done = False, float("nan"), False
    while not done:
        t0 = time.perf_counter()
        action, _ = policy.predict(obs, deterministic=True)
        times.append(time.perf_counter() - t0)
        obs, _, terminated, truncated, info = env.step(np.asarray(action).reshape(3))
        ended = bool(terminated) and (bool(info["out_of_range"]) or not continue_after_success)
        done = ended or bool(truncated) or (max_steps is not None and len(req) + 1 >= max_steps)
        req.append(np.asarray(info["requested_action"], float))
        app.append(np.asarray(info["applied_action"], float))
        o = split_observation(observation_array(obs))
        states.append(np.r_[o["q"], o["qd"]])
        true.append(_true_state(env, states[-1]))
        contacts.append(np.asarray(info.get("contact", np.zeros(3)), dtype=float).reshape(3))
        p_ee.append(np.asarray(info["p_ee"], float))
        if hasattr(policy, "last_info"):
            pinfo.append(dict(policy.last_info))
        if info["is_success"] and not success:
            success, t_goal = True, len(req) * dt
    r_arr, a_arr = np.array(req), np.array(app)
    last = split_observation(observation_array(obs))
    lim = np.asarray(cfg.u_max, dtype=float)
    return EpisodeRecord(
        policy=name,
        seed=episode.seed,
        success=success,
        steps=len(req),
        time_to_goal=t_goal,
        final_error=float(info["distance"]),
        effort=float(np.sum(r_diag * a_arr**2)),
        peak_u=np.max(np.abs(r_arr), axis=0).tolist(),
        limit_violations=int(np.sum(np.any(np.abs(r_arr) > lim, axis=1))),
        constraint_violations=count_violations(env, true, a_arr, np.array(contacts)),
        compute_times=times,
        states=np.array(states) if keep_trajectory else None,
        p_ee=np.array(p_ee) if keep_trajectory else None,
        requested=r_arr if keep_trajectory else None,
        applied=a_arr if keep_trajectory else None,
        goal=np.asarray(last["p_goal"], float) if keep_trajectory else None,
        policy_info=pinfo if keep_trajectory and pinfo else None,
    )


def _true_state(env: gym.Env, observed: FloatArray) -> FloatArray:
    """The plant's true state (6,) (``env.unwrapped.state``, whatever a sensor perturbation shows the
    policy), or ``observed`` for an env without one."""
    state = getattr(env.unwrapped, "state", None)
    return observed.copy() if state is None else np.asarray(state, dtype=float).reshape(6).copy()


def count_violations(
    env: gym.Env,
    states: Sequence[FloatArray] | FloatArray,
    applied: FloatArray,
    contacts: FloatArray | None = None,
) -> int:
    """Steps beyond a limit of ``env``, judged on the plant's true state.

    Args:
        env: the env (its config's limits: ``u_max``, ``params.q_min/q_max/qd_max``, ``dt``, model).
        states: true states (T + 1, 6), [rad, rad, m, rad/s, rad/s, m/s], before and after each step.
        applied: the applied actions (T, 3).
        contacts: ``info["contact"]`` of each step (T, 3), -1/0/+1 at a joint stop (None: no stops).

    A step counts if its applied action is beyond the actuator limit, its next state is outside the
    joint range or touches a stop (a non-zero contact), its next joint speed exceeds ``qd_max``, or (the
    accel model) its command asks a joint for more than its speed limit, |q̇_k + u_k dt| > q̇_max: the
    motor would saturate, whatever the plant then does.
    """
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    p = cfg.params
    x = np.asarray(states, dtype=float).reshape(-1, 6)
    xs = x[1:]
    lim, qd_max = np.asarray(cfg.u_max, float), np.asarray(p.qd_max, float)
    applied = np.asarray(applied, dtype=float).reshape(-1, 3)
    bad = np.any(np.abs(applied) > lim * (1 + LIMIT_ROUND_OFF), axis=1)
    bad |= np.any(xs[:, :3] < np.asarray(p.q_min), axis=1) | np.any(xs[:, :3] > np.asarray(p.q_max), axis=1)
    bad |= np.any(np.abs(xs[:, 3:]) > qd_max, axis=1)
    if contacts is not None and len(contacts):
        bad |= np.any(np.asarray(contacts).reshape(-1, 3) != 0, axis=1)
    if cfg.dynamics == "accel":
        bad |= speed_demand_exceeded(x[:-1, 3:], applied, qd_max, float(cfg.dt))
    return int(np.sum(bad))


#: Relative round-off allowed on a limit before a step counts as beyond it: a command clipped onto the
#: limit (``clip_speed_demand``) lands on it to the last bit or one ulp over, which is no saturation.
LIMIT_ROUND_OFF = 1e-12


def speed_demand_exceeded(qd: FloatArray, applied: FloatArray, qd_max: FloatArray, dt: float) -> FloatArray:
    """Per step (T,): some accel-model command asked a joint for more than its speed limit,
    |q̇_k + u_k dt| > q̇_max (beyond :data:`LIMIT_ROUND_OFF`). ``qd`` (T, 3) true rates before each
    command (rad/s, rad/s, m/s), ``applied`` (T, 3) the commands (rad/s², rad/s², m/s²), ``qd_max``
    (3,), ``dt`` s."""
    demand = np.asarray(qd, dtype=float) + np.asarray(applied, dtype=float) * dt
    return np.asarray(np.any(np.abs(demand) > np.asarray(qd_max) * (1 + LIMIT_ROUND_OFF), axis=1))


@dataclass
class EvaluationReport:
    """Per-policy metrics and per-episode records of :func:`evaluate`."""

    env: str
    episodes: list[EpisodeRecord]
    metrics: dict[str, dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: env, metrics, and per-episode summaries (no trajectories)."""
        eps = []
        for r in self.episodes:
            d = {k: v for k, v in asdict(r).items() if not isinstance(v, np.ndarray) and k != "policy_info"}
            d.pop("compute_times")
            d.pop("states", None)
            eps.append(d)
        return {"env": self.env, "machine": _machine_note(), "metrics": self.metrics, "episodes": eps}

    def to_markdown(self) -> str:
        """The metrics as a markdown table."""
        head = (
            "| policy | success "
            "| final error (m) | time to goal (s) | effort Σ uᵀRu | peak abs u (per joint) "
            "| limit-violation steps | constraint-violation steps | compute median / p99 / max (ms) |\n"
            "|---|---|---|---|---|---|---|---|---|\n"
        )
        rows = []
        for name, m in self.metrics.items():
            peak = ", ".join(f"{v:.3g}" for v in m["peak_u"])
            rows.append(
                f"| {name} | {m['success_rate']:.0%} ({m['episodes']}) | {m['final_error_mean']:.4f} "
                f"| {m['time_to_goal_mean']:.1f} | {m['effort_mean']:.4g} | {peak} "
                f"| {m['limit_violation_steps']} | {m['constraint_violation_steps']} "
                f"| {m['compute_ms_median']:.3f} / {m['compute_ms_p99']:.3f} / {m['compute_ms_max']:.1f} |"
            )
        return head + "\n".join(rows) + "\n"

    def write(self, json_path: str | Path | None = None, md_path: str | Path | None = None) -> None:
        """Write the JSON and/or the markdown table (parent directories are created)."""
        if json_path is not None:
            Path(json_path).parent.mkdir(parents=True, exist_ok=True)
            Path(json_path).write_text(json.dumps(self.to_dict(), indent=2, default=json_default) + "\n")
        if md_path is not None:
            Path(md_path).parent.mkdir(parents=True, exist_ok=True)
            n_eps = len({r.seed for r in self.episodes})
            Path(md_path).write_text(
                f"Evaluation on `{self.env}`, {n_eps} seeded episode(s). {_machine_note()}\n\n"
                + self.to_markdown()
            )


def _machine_note() -> str:
    """Where compute times were measured (they depend on the machine and its load)."""
    import os
    import platform

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"Compute times: {platform.machine()}, {os.cpu_count()} cores, load average {load:.1f} at the "
        "end of the run (a shared machine inflates the p99 and max)."
    )


def json_default(o: Any) -> Any:
    """``json.dumps`` fallback for numpy scalars and arrays."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o)}")


def summarize(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """Aggregate metrics of one policy's episodes."""
    if not records:
        raise ValueError("no episodes to summarize")
    succ = [r for r in records if r.success]
    times = np.concatenate([np.asarray(r.compute_times) for r in records]) * 1e3
    return {
        "episodes": len(records),
        "success_rate": len(succ) / len(records),
        "final_error_mean": float(np.mean([r.final_error for r in records])),
        "final_error_max": float(np.max([r.final_error for r in records])),
        "time_to_goal_mean": float(np.mean([r.time_to_goal for r in succ])) if succ else float("nan"),
        "effort_mean": float(np.mean([r.effort for r in records])),
        "peak_u": np.max([r.peak_u for r in records], axis=0).tolist(),
        "limit_violation_steps": int(sum(r.limit_violations for r in records)),
        "constraint_violation_steps": int(sum(r.constraint_violations for r in records)),
        "compute_ms_median": float(np.median(times)),
        "compute_ms_p99": float(np.percentile(times, 99)),
        "compute_ms_max": float(np.max(times)),
        "steps": int(sum(r.steps for r in records)),
    }


def evaluate(
    policies: Mapping[str, PolicySpec],
    env: EnvSpec = "ReachBoom-v0",
    env_kwargs: Mapping[str, Any] | None = None,
    suite: Sequence[Episode] | int = 20,
    progress: bool = True,
    keep_trajectories: bool = False,
    on_episode: Callable[[EpisodeRecord], None] | None = None,
    continue_after_success: bool = False,
    max_steps: int | None = None,
) -> EvaluationReport:
    """Run every policy on every episode of the suite.

    Args:
        policies: name -> policy (with ``predict``), registered name, or factory ``f(env)``.
        env: env id (made with ``env_kwargs``) or a factory ``f() -> env``.
        env_kwargs: keyword arguments of ``gym.make``.
        suite: episodes, or an int n for :func:`random_suite` (n, seed 0).
        progress: show a tqdm progress bar.
        keep_trajectories: keep states, end-effector path and actions in each record.
        on_episode: called with each finished record (e.g. to write results as they come).
        continue_after_success, max_steps: as in :func:`run_episode`.

    Returns:
        An :class:`EvaluationReport`.
    """
    if not policies:
        raise ValueError("give at least one policy")
    episodes = random_suite(suite) if isinstance(suite, int) else list(suite)
    if not episodes:
        raise ValueError("the suite is empty")
    from tqdm.auto import tqdm

    e = _make_env(env, env_kwargs)
    env_name = env if isinstance(env, str) else getattr(e.spec, "id", None) or type(e.unwrapped).__name__
    records: list[EpisodeRecord] = []
    metrics: dict[str, dict[str, Any]] = {}
    try:
        bar = tqdm(total=len(policies) * len(episodes), disable=not progress, desc="evaluate", unit="ep")
        for name, spec in policies.items():
            policy = _resolve_policy(spec, e)
            mine = []
            for ep in episodes:
                rec = run_episode(e, policy, ep, name, keep_trajectories, continue_after_success, max_steps)
                mine.append(rec)
                if on_episode is not None:
                    on_episode(rec)
                bar.update(1)
                bar.set_postfix(policy=name, success=f"{np.mean([r.success for r in mine]):.0%}")
            metrics[name] = summarize(mine)
            records += mine
        bar.close()
    finally:
        e.close()
    return EvaluationReport(str(env_name), records, metrics)
