"""The robustness study: policies x perturbation levels x a seeded goal suite, as a resumable sweep.

>>> from studies.robustness import StudyConfig, run_study                            # doctest: +SKIP
>>> study = run_study(StudyConfig(), "docs/results/robustness_cells.jsonl")
>>> study.write("docs/results/robustness.json", "docs/results/robustness.md", "docs/figures")

One *cell* is (policy, perturbation, level): the policy runs the whole goal suite on
``reachboom_gym.perturbations.make_env(perturbation, level, seed)`` (level 0: the shared ``nominal``
cell). Cells run through :func:`studies.sweep.run_sweep` (local processes by default, Ray when given
an address), each written to the JSONL file as it finishes, so an interrupted study resumes.

Per cell, besides the evaluation harness's metrics (:func:`policies.evaluation.summarize`: success
rate, final error, time to goal, effort, peak |u|, actuator-limit violation steps, constraint-violation
steps, compute time):

- ``failure_rate``: the safety-gym style cost rate, the fraction of episodes with any violation (a
  requested action beyond the actuator limit, or a step the env flags: any constraint g > 0 on the
  true state: joint range, joint speed);
- ``range_violation_episodes`` / ``speed_violation_episodes`` / ``peak_speed_ratio`` /
  ``true_violation_steps``: the same on the plant's true state by kind (:class:`TrueStateRecorder`);
- ``limit_violation_episodes``: episodes with any requested action beyond the actuator limit;
- ``cvar_final_error``: CVaR at ``cvar_alpha`` of the final end-effector error, the mean of the worst
  ceil(alpha * n) episodes (m).

Policies are registered names (:mod:`policies.registry`) or ``learned:PATH`` (a model file or folder,
or a shipped model's name such as ``learned:ppo``, loaded by ``policies.learned.LearnedPolicy.load``;
that module comes with the learned-policies work). Adding a policy to a finished study and running it
again computes only the new policy's cells.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from policies.base import FloatArray
from policies.evaluation import EpisodeRecord, random_suite, run_episode, summarize
from reachboom_gym.config import split_observation
from reachboom_gym.plotting import save_figure
from studies.sweep import run_sweep

#: The default study's policies: open-loop SCP, SCP-MPC (plain, with the joint-speed limits, with the
#: velocity-innovation offset-free option, behind the Kalman filter alone, and ``mpc_robust``: behind
#: the delay-identifying filter bank with speed-cap identification and the estimated disturbance
#: compensated, see :data:`MPC_NOTES`), PD (the paper's, unsaturated) and PD
#: saturated at the actuator limits, and the shipped learned policies (the MPC distilled into a network,
#: and PPO).
DEFAULT_POLICIES = (
    "scp",
    "mpc",
    "mpc_speed_limited",
    "mpc_offset_free",
    "mpc_kf",
    "mpc_robust",
    "mpc_robust_speed_limited",
    "pd",
    "pd_saturated",
    "learned:distilled_mpc",
    "learned:ppo",
)
#: What each SCP-MPC variant of the study is, for the report (the variants are registered in
#: :mod:`policies.registry`; the estimator is :mod:`policies.estimation`).
MPC_NOTES: dict[str, str] = {
    "mpc": "SCP-MPC (real-time iteration, 10 s receding horizon) on the measured state",
    "mpc_speed_limited": "the same with the joint-speed limits as planner state bounds",
    "mpc_offset_free": "the same with an input-disturbance estimate from the velocity innovation (gain 0.3), "
    "subtracted from the command",
    "mpc_kf": "SCP-MPC on the estimate of a Kalman filter (accel model with an input-disturbance state per "
    "joint, no delay, no compensation)",
    "mpc_robust": "SCP-MPC behind the filter bank of `policies.estimation.DelayBank`: one Kalman filter "
    "(accel model + input disturbance w per joint, q'' = u + w) per candidate actuation delay of 0-3 "
    "periods, each predicting with the command the plant received (u[k-d], the delayed-input model), "
    "weighted by innovation likelihood (MMAE); the MPC plans from the most probable filter's state "
    "propagated over that delay with the commands already sent (Smith predictor) and the estimated w is "
    "subtracted from its command (offset-free). A joint whose measured rate stays flat while the model "
    "expects it to accelerate is identified as speed-capped (the deployer's no-load speed): the filters "
    "then predict with the capped input, so w does not wind up. It reads only observations and its own "
    "commands: delay and cap are identified online, never read from the env",
    "mpc_robust_speed_limited": "`mpc_robust`'s filter bank around the speed-limited MPC, which plans to 0.9 "
    "of the joint-speed limits (`policies.registry.ROBUST_SPEED_MARGIN`), so a perturbed plant's tracking "
    "error stays within the true limit: it trades time to goal for staying within the speed limits (the "
    "safety table below; the study judges the boom's true length rate, which hysteresis can push past the "
    "deployer's, and noisy rate readings make it brake or speed up on noise)",
}
#: The policies run on the breaking-point (stress) grid: the SCP-MPC variants the target is about.
DEFAULT_STRESS_POLICIES = ("mpc", "mpc_offset_free", "mpc_kf", "mpc_robust", "mpc_robust_speed_limited")
#: The env of the study (the accel model; gravity only matters to the torque-plant perturbations, and
#: ReachBot is a Mars-cave robot: on Earth the XL430s cannot hold much of the goal region).
DEFAULT_ENV_KWARGS: dict[str, Any] = {"gravity": "mars"}


def default_stress_policies(policies: Sequence[str]) -> tuple[str, ...]:
    """The stress-grid policies of a study of ``policies``: those of :data:`DEFAULT_STRESS_POLICIES` in it."""
    return tuple(p for p in DEFAULT_STRESS_POLICIES if p in policies)


#: The issue's target per envelope cell: at least this success rate, and no actuator-limit violation.
TARGET_SUCCESS = 0.95


def meets_target(row: Mapping[str, Any], winnable_only: bool = False) -> bool:
    """Whether a cell's metrics ``row`` meet the target (>= :data:`TARGET_SUCCESS` success and zero
    actuator-limit violation steps); ``winnable_only`` counts only episodes some admissible input could
    have won (``success_rate_recoverable``, where the study judged it)."""
    rate = row.get("success_rate_recoverable", row["success_rate"]) if winnable_only else row["success_rate"]
    return bool(rate >= TARGET_SUCCESS and row["limit_violation_steps"] == 0)


def default_grid() -> dict[str, tuple[float, ...]]:
    """Every registered perturbation at its three default (envelope) levels (see the catalogue)."""
    from reachboom_gym.perturbations import PERTURBATIONS

    return {name: p.levels for name, p in PERTURBATIONS.items()}


def stress_grid() -> dict[str, tuple[float, ...]]:
    """Every registered perturbation at its breaking-point levels beyond the envelope."""
    from reachboom_gym.perturbations import PERTURBATIONS

    return {name: p.stress_levels for name, p in PERTURBATIONS.items() if p.stress_levels}


@dataclass(frozen=True)
class StudyConfig:
    """What the study runs.

    Attributes:
        policies: policy specs (registered names or ``learned:PATH``).
        grid: perturbation name -> levels (a nominal level-0 cell per policy is always added).
        stress_grid: perturbation name -> breaking-point levels, run for ``stress_policies`` only.
        stress_policies: policy specs of the stress grid; None: :func:`default_stress_policies`.
        goals: size of the seeded goal suite (reset seeds goal_seed .. goal_seed + goals - 1).
        goal_seed: first reset seed.
        perturbation_seed: base seed of the perturbations' random parts.
        env_id: Gymnasium id.
        env_kwargs: ``gym.make`` keyword arguments (JSON-able).
        cvar_alpha: tail fraction of the CVaR of the final error.
    """

    policies: tuple[str, ...] = DEFAULT_POLICIES
    grid: Mapping[str, tuple[float, ...]] = field(default_factory=default_grid)
    stress_grid: Mapping[str, tuple[float, ...]] = field(default_factory=stress_grid)
    stress_policies: tuple[str, ...] | None = None
    goals: int = 20
    goal_seed: int = 0
    perturbation_seed: int = 0
    env_id: str = "ReachBoom-v0"
    env_kwargs: Mapping[str, Any] = field(default_factory=lambda: dict(DEFAULT_ENV_KWARGS))
    cvar_alpha: float = 0.1

    def __post_init__(self) -> None:
        from reachboom_gym.perturbations import get_perturbation

        if not self.policies:
            raise ValueError("give at least one policy")
        if self.stress_policies is None:
            object.__setattr__(self, "stress_policies", default_stress_policies(self.policies))
        if int(self.goals) != self.goals or self.goals < 1:
            raise ValueError(f"goals must be an integer >= 1, got {self.goals!r}")
        if not (0.0 < self.cvar_alpha <= 1.0):
            raise ValueError(f"cvar_alpha must be in (0, 1], got {self.cvar_alpha!r}")
        for grid in (self.grid, self.stress_grid):
            for name, levels in grid.items():
                p = get_perturbation(name)
                for lv in levels:
                    p.check_level(lv)
        for name, levels in self.stress_grid.items():
            both = sorted(set(map(float, levels)) & set(map(float, self.grid.get(name, ()))))
            if both:
                raise ValueError(f"{name} levels {both} are in both the grid and the stress grid")

    def cells(self) -> list[dict[str, Any]]:
        """The sweep's cells: for each policy, the nominal cell then every (perturbation, level) of the
        grid (``"grid": "default"``); then the stress grid's for each stress policy (``"stress"``).
        A revised policy's cells carry its ``policy_version`` (:data:`policies.registry.POLICY_VERSIONS`),
        so its key changes with it and a resumed study recomputes it."""
        common = {
            "goals": int(self.goals),
            "goal_seed": int(self.goal_seed),
            "perturbation_seed": int(self.perturbation_seed),
            "env_id": self.env_id,
            "env_kwargs": dict(self.env_kwargs),
            "cvar_alpha": float(self.cvar_alpha),
        }
        from policies.registry import policy_version

        def tagged(pol: str, cell: dict[str, Any]) -> dict[str, Any]:
            v = policy_version(pol)
            return {**cell, **common, **({"policy_version": v} if v is not None else {})}

        out = []
        for pol in self.policies:
            out.append(
                tagged(pol, {"policy": pol, "perturbation": "nominal", "level": 0.0, "grid": "default"})
            )
            for name, levels in self.grid.items():
                for lv in levels:
                    if float(lv) != 0.0:
                        cell = {"policy": pol, "perturbation": name, "level": float(lv), "grid": "default"}
                        out.append(tagged(pol, cell))
        for pol in self.stress_policies or ():
            for name, levels in self.stress_grid.items():
                for lv in levels:
                    if float(lv) != 0.0:
                        cell = {"policy": pol, "perturbation": name, "level": float(lv), "grid": "stress"}
                        out.append(tagged(pol, cell))
        return out


def make_study_policy(spec: str, env: Any) -> Any:
    """A policy from a registered name or ``learned:PATH`` (``ValueError`` for anything else)."""
    if spec.startswith("learned:"):
        try:
            from policies.learned import LearnedPolicy  # type: ignore[import-not-found,unused-ignore]
        except ImportError:
            raise ValueError(
                f"policy {spec!r} needs policies.learned (the learned-policies work), which is not installed"
            ) from None
        from policies.base import env_config

        return LearnedPolicy.load(spec.split(":", 1)[1], env_config(env).u_max)
    from policies.registry import make_policy

    return make_policy(spec, env)


def cvar(values: Sequence[float], alpha: float) -> float:
    """Mean of the worst (largest) ceil(alpha * n) values."""
    v = np.sort(np.asarray(values, dtype=float))[::-1]
    if v.size == 0:
        raise ValueError("cvar of no values")
    k = max(1, math.ceil(alpha * v.size - 1e-12))
    return float(np.mean(v[:k]))


class TrueStateRecorder(gym.Wrapper[Any, Any, Any, Any]):
    """Records the plant's *true* state and the env's own violation flag, whatever the policy observes.

    Sensor perturbations change the observations (and so the harness's trajectories, which are built
    from them); the study judges safety on ``env.unwrapped.state`` and ``info["violation"]`` instead.
    ``states`` is (T+1, 6) of the current episode, ``violation_steps`` its count of flagged steps.
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.states: list[FloatArray] = []
        self.violation_steps = 0
        self.goal_q: FloatArray = np.zeros(3)
        self.pushes: list[tuple[int, FloatArray]] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, Any]:
        out = self.env.reset(seed=seed, options=options)
        self.states = [np.asarray(self.env.unwrapped.state, dtype=np.float64)]  # type: ignore[attr-defined]
        self.violation_steps = 0
        self.goal_q = np.asarray(split_observation(np.asarray(out[0], dtype=float))["q_goal"], dtype=float)
        self.pushes = []
        return out

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        out = self.env.step(action)
        self.states.append(np.asarray(self.env.unwrapped.state, dtype=np.float64))  # type: ignore[attr-defined]
        self.violation_steps += bool(out[4].get("violation", False))
        if "push" in (out[4].get("backend") or {}):
            self.pushes.append((len(self.states) - 1, self.states[-1].copy()))
        return out


def episode_bounds(env: TrueStateRecorder, perturbation: str) -> dict[str, Any]:
    """The physical bound of the episode just run (:mod:`reachboom_gym.perturbations.bounds`).

    Returns ``{"recoverable": bool | None, ...details}``: None where no bound applies (the perturbation
    or the episode gives none), False where no admissible input could have succeeded: after a push, a
    joint had to leave its range or the bang-bang return to the goal at rest needed longer than the
    episode had left; on a torque plant, the goal's gravity load exceeds the torque limits.
    """
    from reachboom_gym.perturbations.backends import ComputedTorqueBackend
    from reachboom_gym.perturbations.bounds import holdable, push_bounds

    base = env.unwrapped
    cfg = base.config  # type: ignore[attr-defined]
    if perturbation == "push" and env.pushes:
        k, x = env.pushes[0]
        b = push_bounds(x, env.goal_q, (cfg.max_episode_steps - k) * cfg.dt, cfg.params, cfg.u_max_array)
        return {"recoverable": not (b["unavoidable_exit"] or b["too_late"]), **b}
    plant = getattr(base, "backend", None)
    while plant is not None and not isinstance(plant, ComputedTorqueBackend):
        plant = getattr(plant, "inner", None)
    if plant is not None:
        ok = holdable(env.goal_q, plant.plant_params, plant.torque_max)
        return {"recoverable": ok, "goal_holdable": ok}
    return {"recoverable": None}


def violation_kinds(states: Any, params: Any, violation_steps: int = 0) -> dict[str, Any]:
    """What one episode violated, from its true trajectory ``states`` (T+1, 6).

    Returns:
        ``left_range`` (a joint left its range: the episode ended there), ``over_speed`` (some joint
        rate beyond its limit), ``peak_speed_ratio`` (max_t,i |qd_i| / qd_max_i, after the start) and
        ``violation_steps`` (steps the env flagged, passed through).
    """
    xs = np.asarray(states, dtype=float)[1:]
    lo, hi, vmax = np.asarray(params.q_min), np.asarray(params.q_max), np.asarray(params.qd_max)
    ratio = float(np.max(np.abs(xs[:, 3:]) / vmax)) if xs.size else 0.0
    return {
        "left_range": bool(np.any(xs[:, :3] < lo) or np.any(xs[:, :3] > hi)),
        "over_speed": ratio > 1.0,
        "peak_speed_ratio": ratio,
        "violation_steps": int(violation_steps),
    }


def cell_metrics(
    records: Sequence[EpisodeRecord], alpha: float, kinds: Sequence[Mapping[str, Any]] | None = None
) -> dict[str, Any]:
    """The harness's summary plus failure rate, violation episodes by kind and the CVaR final error.

    Args:
        records: one cell's episodes.
        alpha: CVaR tail fraction.
        kinds: per-episode :func:`violation_kinds` on the true states. With them the failure rate and
            ``true_violation_steps`` come from the true states; without, from the harness's counts.
    """
    m = summarize(records)
    if kinds is None:
        bad = [r.limit_violations > 0 or r.constraint_violations > 0 for r in records]
    else:
        bad = [
            r.limit_violations > 0 or k["violation_steps"] > 0 for r, k in zip(records, kinds, strict=True)
        ]
        m["true_violation_steps"] = int(sum(k["violation_steps"] for k in kinds))
        m["range_violation_episodes"] = int(sum(k["left_range"] for k in kinds))
        m["speed_violation_episodes"] = int(sum(k["over_speed"] for k in kinds))
        m["peak_speed_ratio"] = float(max(k["peak_speed_ratio"] for k in kinds))
        judged = [k for k in kinds if k.get("recoverable") is not None]
        if judged:
            # episodes no admissible input could have won (studies.robustness.episode_bounds)
            m["unrecoverable_episodes"] = int(sum(not k["recoverable"] for k in judged))
            m["unavoidable_exit_episodes"] = int(sum(bool(k.get("unavoidable_exit")) for k in judged))
            m["too_late_episodes"] = int(sum(bool(k.get("too_late")) for k in judged))
            m["unholdable_goal_episodes"] = int(sum(k.get("goal_holdable") is False for k in judged))
            ok = [r.success for r, k in zip(records, kinds, strict=True) if k.get("recoverable") is not False]
            m["success_rate_recoverable"] = float(np.mean(ok)) if ok else float("nan")
    m["failure_rate"] = float(np.mean(bad))
    m["limit_violation_episodes"] = int(sum(r.limit_violations > 0 for r in records))
    m["cvar_alpha"] = alpha
    m["cvar_final_error"] = cvar([r.final_error for r in records], alpha)
    return m


def run_cell(cell: Mapping[str, Any]) -> dict[str, Any]:
    """The sweep worker: run one (policy, perturbation, level) over the goal suite.

    Returns:
        ``{"metrics": ..., "episodes": [per-episode summary, ...]}`` (JSON-able).
    """
    import reachboom_gym  # noqa: F401
    from reachboom_gym.perturbations import make_env

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    env = TrueStateRecorder(
        make_env(
            str(cell["perturbation"]),
            float(cell["level"]),
            seed=int(cell["perturbation_seed"]),
            env_id=str(cell["env_id"]),
            **dict(cell["env_kwargs"]),
        )
    )
    try:
        policy = make_study_policy(str(cell["policy"]), env)
        params = env.unwrapped.config.params  # type: ignore[attr-defined]
        records, kinds = [], []
        for ep in random_suite(int(cell["goals"]), int(cell["goal_seed"])):
            rec = run_episode(env, policy, ep, str(cell["policy"]))
            kinds.append(
                {
                    **violation_kinds(env.states, params, env.violation_steps),
                    **episode_bounds(env, str(cell["perturbation"])),
                }
            )
            records.append(rec)
    finally:
        env.close()
    drop = ("compute_times", "states", "p_ee", "requested", "applied", "goal", "policy_info")
    episodes = [
        {**{k: v for k, v in asdict(r).items() if k not in drop}, **kd}
        for r, kd in zip(records, kinds, strict=True)
    ]
    return {"metrics": cell_metrics(records, float(cell["cvar_alpha"]), kinds), "episodes": episodes}


@dataclass
class StudyResult:
    """All cells of a study: ``rows`` are flat dicts (policy, perturbation, level, metrics...)."""

    config: StudyConfig
    rows: list[dict[str, Any]]
    computed: int | None = None

    def row(self, policy: str, perturbation: str, level: float) -> dict[str, Any]:
        """The row of one cell (``KeyError`` if absent)."""
        for r in self.rows:
            if r["policy"] == policy and r["perturbation"] == perturbation and r["level"] == float(level):
                return r
        raise KeyError((policy, perturbation, level))

    def breakdowns(
        self, policy: str = "mpc", min_success: float = 0.95, grid: str = "default"
    ) -> list[dict[str, Any]]:
        """Cells of ``grid`` where ``policy`` misses ``min_success`` or has any actuator-limit violation."""
        return [
            r
            for r in self.rows
            if r["policy"] == policy
            and r.get("grid", "default") == grid
            and (r["success_rate"] < min_success or r["limit_violation_steps"] > 0)
        ]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the config and every cell's metrics."""
        cfg = asdict(self.config)
        cfg["grid"] = {k: list(v) for k, v in self.config.grid.items()}
        cfg["stress_grid"] = {k: list(v) for k, v in self.config.stress_grid.items()}
        cfg["policies"] = list(self.config.policies)
        cfg["stress_policies"] = list(self.config.stress_policies or ())
        return {"config": cfg, "cells": self.rows}

    def write(
        self,
        json_path: str | Path | None = None,
        md_path: str | Path | None = None,
        fig_dir: str | Path | None = None,
        wall_time_s: float | None = None,
        summary_path: str | Path | None = None,
        summary_root: str | Path = ".",
    ) -> list[Path]:
        """Write the JSON, the markdown report, the figures and (``summary_path``) the compact summary
        whose figure links are relative to ``summary_root`` (the README's folder); returns the paths."""
        out: list[Path] = []
        if json_path is not None:
            p = Path(json_path)
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
            out.append(p)
        figs = plot_study(self, fig_dir) if fig_dir is not None else []
        if md_path is not None:
            p = Path(md_path)
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(study_markdown(self, figs, p.parent, wall_time_s))
            out.append(p)
        if summary_path is not None:
            p = Path(summary_path)
            p.parent.mkdir(parents=True, exist_ok=True)
            link = os.path.relpath(md_path, summary_root) if md_path is not None else None
            p.write_text(study_summary_markdown(self, figs, Path(summary_root), link))
            out.append(p)
        return out + figs


def rows_from_records(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Flat rows (policy, perturbation, level, then the metrics) from sweep records."""
    rows = []
    for rec in records:
        c = rec["cell"]
        rows.append(
            {
                "policy": c["policy"],
                "perturbation": c["perturbation"],
                "level": float(c["level"]),
                "grid": c.get("grid", "default"),
                **rec["result"]["metrics"],
                "elapsed_s": rec.get("elapsed_s"),
                "finished": rec.get("finished"),
            }
        )
    return rows


def run_study(
    config: StudyConfig,
    results_path: str | Path,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
) -> StudyResult:
    """Run (or resume) the study; cells already in ``results_path`` are not redone.

    Args:
        config: the study.
        results_path: the JSONL cell file (see :func:`studies.sweep.run_sweep`).
        workers: processes / Ray CPUs (None: CPU count; 1: this process).
        ray_address: None (local processes), ``"local"``, ``"auto"`` or ``"HOST:PORT"``.
        progress: show a progress bar.
    """
    new: list[str] = []
    recs = run_sweep(
        config.cells(),
        run_cell,
        results_path,
        workers=workers,
        ray_address=ray_address,
        progress=progress,
        desc="robustness",
        on_result=lambda r: new.append(r["key"]),
    )
    return StudyResult(config, rows_from_records(recs), computed=len(new))


# --------------------------------------------------------------------------------------------- report
def _in(r: Mapping[str, Any], grid: str | None) -> bool:
    return grid is None or r.get("grid", "default") == grid


def _levels_of(study: StudyResult, name: str, grid: str | None = "default") -> list[float]:
    return sorted({r["level"] for r in study.rows if r["perturbation"] == name and _in(r, grid)})


def _perturbations_of(study: StudyResult, grid: str | None = "default") -> list[str]:
    names: list[str] = []
    for r in study.rows:
        if r["perturbation"] != "nominal" and r["perturbation"] not in names and _in(r, grid):
            names.append(r["perturbation"])
    return names


def _policies_of(study: StudyResult, grid: str | None = "default") -> list[str]:
    names: list[str] = []
    for r in study.rows:
        if r["policy"] not in names and _in(r, grid):
            names.append(r["policy"])
    return names


def _series(
    study: StudyResult, policy: str, name: str, key: str, grid: str | None = "default"
) -> tuple[list[float], list[float]]:
    """(levels incl. 0 from the nominal cell, values) of one metric (``grid`` None: both grids)."""
    xs, ys = [], []
    try:
        nom = study.row(policy, "nominal", 0.0)
        xs.append(0.0)
        ys.append(float(nom.get(key, math.nan)))
    except KeyError:
        pass
    for lv in _levels_of(study, name, grid):
        try:
            r = study.row(policy, name, lv)
        except KeyError:
            continue
        xs.append(lv)
        ys.append(float(r.get(key, math.nan)))
    order = np.argsort(xs)
    return [xs[i] for i in order], [ys[i] for i in order]


def plot_study(study: StudyResult, fig_dir: str | Path) -> list[Path]:
    """``robustness_success.png``, ``robustness_violations.png`` and ``robustness_cvar.png``.

    One panel per perturbation, x = level (0 = nominal), one line per policy.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    perts, pols = _perturbations_of(study), _policies_of(study)
    if not perts:
        return []
    specs = [
        ("success", "success_rate", "success rate", False),
        ("violations", "failure_rate", "episodes with any violation", False),
        ("limit_violations", "limit_violation_episodes", "episodes beyond the actuator limit", False),
        ("range", "range_violation_episodes", "episodes that left the joint range", False),
        ("cvar", "cvar_final_error", f"CVaR{study.config.cvar_alpha:.0%} final error (m)", True),
    ]
    out = []
    ncol = min(5, len(perts))
    nrow = math.ceil(len(perts) / ncol)
    for tag, key, label, logy in specs:
        fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.6 * nrow + 0.6), squeeze=False)
        for ax, name in zip(axes.flat, perts, strict=False):
            for i, pol in enumerate(pols):
                xs, ys = _series(study, pol, name, key)
                if xs and not any(math.isnan(y) for y in ys):
                    ax.plot(
                        xs,
                        ys,
                        marker="osD^v*"[i % 6],
                        ms=4,
                        lw=1.2,
                        ls=("-", "--", ":", "-.")[i % 4],
                        label=pol,
                        color=f"C{i}",
                        alpha=0.85,
                    )
            ax.set_title(name, fontsize=9)
            ax.set_xlabel("level", fontsize=8)
            ax.tick_params(labelsize=7)
            if logy:
                ax.set_yscale("log")
            elif key not in ("limit_violation_episodes", "range_violation_episodes"):
                ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(perts) :]:
            ax.axis("off")
        axes[0, 0].set_ylabel(label, fontsize=8)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=len(pols), fontsize=8, frameon=False)
        fig.suptitle(
            f"Robustness: {label} vs perturbation level ({study.config.goals} goals per cell)", fontsize=10
        )
        fig.tight_layout(rect=(0, 0.06, 1, 0.95))
        out.append(save_figure(fig, fig_dir / f"robustness_{tag}.png"))
    bp = plot_breaking_points(study, fig_dir)
    return out + ([bp] if bp is not None else [])


def plot_breaking_points(study: StudyResult, fig_dir: str | Path) -> Path | None:
    """``robustness_breaking_points.png``: success vs level over envelope and stress levels, per
    perturbation, for the stress policies; the envelope's end is a dashed line (None: no stress cells)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    perts, pols = _perturbations_of(study, "stress"), _policies_of(study, "stress")
    if not perts:
        return None
    ncol = min(4, len(perts))
    nrow = math.ceil(len(perts) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.6 * nrow + 0.6), squeeze=False)
    for ax, name in zip(axes.flat, perts, strict=False):
        for i, pol in enumerate(pols):
            xs, ys = _series(study, pol, name, "success_rate", grid=None)
            ax.plot(xs, ys, marker="osD^v*"[i % 6], ms=4, lw=1.2, label=pol, color=f"C{i}", alpha=0.85)
        env_levels = _levels_of(study, name, "default")
        if env_levels:
            ax.axvline(env_levels[-1], color="k", ls="--", lw=0.8)
        ax.axhline(0.95, color="grey", ls=":", lw=0.8)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("level (dashed: end of the envelope)", fontsize=7)
        ax.set_ylim(-0.05, 1.05)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(perts) :]:
        ax.axis("off")
    axes[0, 0].set_ylabel("success rate", fontsize=8)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(pols), fontsize=8, frameon=False)
    fig.suptitle("Breaking points: success over the envelope and the stress levels", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.95))
    return save_figure(fig, Path(fig_dir) / "robustness_breaking_points.png")


def _wall_span(study: StudyResult, grid: str) -> float | None:
    """Seconds from the first start to the last finish of ``grid``'s cells (None without timestamps)."""
    rows = [r for r in study.rows if _in(r, grid) and r.get("finished") is not None and r.get("elapsed_s")]
    if not rows:
        return None
    return max(r["finished"] for r in rows) - min(r["finished"] - r["elapsed_s"] for r in rows)


def _fmt_level(lv: float) -> str:
    return f"{lv:g}"


def _md_header(study: StudyResult, wall_time_s: float | None) -> list[str]:
    from reachboom_gym.perturbations import PERTURBATIONS

    cfg = study.config
    last = cfg.goal_seed + cfg.goals - 1
    worst = max(1, math.ceil(cfg.cvar_alpha * cfg.goals))
    lines = [
        "# Robustness study",
        "",
        "Generated by `scripts/robustness.py` (library: `studies.robustness`). Every cell runs one policy",
        f"on {cfg.goals} seeded goals (reset seeds {cfg.goal_seed}..{last}) of `{cfg.env_id}` with",
        f"`{dict(cfg.env_kwargs)}`, perturbation seed {cfg.perturbation_seed}; level 0 is the nominal plant.",
        "Success, time to goal and violations are judged on the *true* state by the env. The failure rate",
        "is the safety-gym style cost rate: episodes with any violation (a requested action beyond the",
        "actuator limit, or any constraint g > 0: limits, joint range, joint speed).",
        f"CVaR{cfg.cvar_alpha:.0%} final error = mean final end-effector error of the worst {worst} episodes.",  # noqa: E501
        "",
    ]
    if wall_time_s is not None and study.computed == 0:
        lines += ["Re-written from the finished cell file (no cell recomputed); the runs' wall times:", ""]
    elif wall_time_s is not None:
        done = len(study.rows) if study.computed is None else study.computed
        cell_s = sum(float(r.get("elapsed_s") or 0.0) for r in study.rows)
        lines += [
            f"Wall time of the run that wrote this: {wall_time_s:.0f} s on {os.cpu_count()} cores, computing "
            f"{done} of {len(study.rows)} cells (the others were resumed from the cell file). Sum of all "
            f"cells' own run times: {cell_s:.0f} s.",
            "",
        ]
    for grid, what in (("default", "default grid (the envelope)"), ("stress", "stress grid")):
        span = _wall_span(study, grid)
        n = sum(1 for r in study.rows if _in(r, grid))
        if span is not None and n:
            lines += [f"The {what}: {n} cells, first start to last finish {span:.0f} s of wall time.", ""]
    notes = [p for p in _mpc_policies(study, None) if p in MPC_NOTES]
    if notes:
        lines += ["## The SCP-MPC variants", ""]
        lines += [f"- `{p}`: {MPC_NOTES[p]}." for p in notes]
        lines.append("")
    lines += ["## Perturbations", "", "| name | what | level means |", "|---|---|---|"]
    for name in _perturbations_of(study):
        p = PERTURBATIONS.get(name)
        if p is not None:
            lines.append(f"| `{name}` | {p.summary} | {p.level_meaning} |")
    return lines


def _cells_of(study: StudyResult, grid: str = "default") -> list[tuple[str, float]]:
    head = [("nominal", 0.0)] if grid == "default" else []
    return head + [(n, lv) for n in _perturbations_of(study, grid) for lv in _levels_of(study, n, grid)]


def _success_cell(study: StudyResult, pol: str, name: str, lv: float) -> str:
    try:
        r = study.row(pol, name, lv)
    except KeyError:
        return "–"
    v = f"{r['success_rate']:.0%}"
    v += f" [{r['limit_violation_episodes']}]" if r["limit_violation_episodes"] else ""
    return v + (f" ({r['unrecoverable_episodes']}u)" if r.get("unrecoverable_episodes") else "")


_LEGEND = (
    "Brackets: episodes with a requested action beyond the actuator limit, when nonzero. (Nu): N episodes "
    "no admissible input could have won (`episode_bounds`: after a push a joint had to leave its range or "
    "could not be back at rest in time; on the torque plant the goal's gravity load exceeds the XL430 "
    "stall torque)."
)


def _md_success(study: StudyResult) -> list[str]:
    pols = _policies_of(study)
    lines = ["", "## Success rate over the envelope (the default grid)", "", _LEGEND, ""]
    lines.append("| perturbation | level | " + " | ".join(pols) + " |")
    lines.append("|---|---|" + "---|" * len(pols))
    for name, lv in _cells_of(study):
        vals = [_success_cell(study, pol, name, lv) for pol in pols]
        lines.append(f"| {name} | {_fmt_level(lv)} | " + " | ".join(vals) + " |")
    return lines


def _mpc_policies(study: StudyResult, grid: str | None = "default") -> list[str]:
    return [p for p in _policies_of(study, grid) if p.startswith("mpc")]


def _envelope_rows(study: StudyResult, policy: str) -> list[dict[str, Any]]:
    """``policy``'s cells of the default grid (the envelope, nominal included)."""
    return [r for r in study.rows if r["policy"] == policy and _in(r, "default")]


def _md_target(study: StudyResult) -> list[str]:
    lines = [
        "",
        "## Target: SCP-MPC >= 95 % success, zero actuator-limit violations, at every envelope level",
        "",
        "Cells meeting it out of all envelope cells (nominal included), counting every episode, and "
        "counting only the episodes some admissible input could have won:",
        "",
        "| policy | cells meeting it | ... on the winnable episodes "
        "| cells below (success; success on winnable) |",
        "|---|---|---|---|",
    ]
    for pol in _mpc_policies(study):
        rows = _envelope_rows(study, pol)
        ok = [r for r in rows if meets_target(r)]
        rec = [r for r in rows if meets_target(r, winnable_only=True)]
        below = [
            f"{r['perturbation']} {_fmt_level(r['level'])} ({r['success_rate']:.0%}; "
            f"{r.get('success_rate_recoverable', r['success_rate']):.0%})"
            for r in rows
            if r not in ok
        ]
        lines.append(
            f"| {pol} | {len(ok)} / {len(rows)} | {len(rec)} / {len(rows)} | {', '.join(below) or '–'} |"
        )
    return lines


def _md_safety(study: StudyResult) -> list[str]:
    """Beyond the target: the SCP-MPC variants' violations of any kind (the safety-gym failure rate)."""
    lines = [
        "",
        "### Safety beyond the target: violations of any kind over the envelope",
        "",
        "Failure rate = share of episodes with any violation (a requested action beyond the actuator "
        "limit, the joint range, or a joint rate beyond its speed limit), judged on the true state:",
        "",
        "| policy | cells with failure rate 0 | mean failure rate | worst cell (failure rate) "
        "| peak speed ratio, median over cells | mean time to goal (s) |",
        "|---|---|---|---|---|---|",
    ]
    for pol in _mpc_policies(study):
        rows = _envelope_rows(study, pol)
        if not rows:
            continue
        clean = sum(1 for r in rows if r["failure_rate"] == 0.0)
        worst = max(rows, key=lambda r: r["failure_rate"])
        peak = float(np.median([r["peak_speed_ratio"] for r in rows]))
        ttg = [r["time_to_goal_mean"] for r in rows if np.isfinite(r["time_to_goal_mean"])]
        lines.append(
            f"| {pol} | {clean} / {len(rows)} | {np.mean([r['failure_rate'] for r in rows]):.0%} "
            f"| {worst['perturbation']} {_fmt_level(worst['level'])} ({worst['failure_rate']:.0%}) "
            f"| {peak:.3f} | {np.mean(ttg) if ttg else float('nan'):.1f} |"
        )
    return lines


def _breakdown_line(r: Mapping[str, Any]) -> str:
    line = (
        f"- `{r['perturbation']}` level {_fmt_level(r['level'])}: success {r['success_rate']:.0%}, "
        f"limit-violation steps {r['limit_violation_steps']}, left the range in "
        f"{r.get('range_violation_episodes', '–')} episodes, mean final error {r['final_error_mean']:.3f} m, "
        f"CVaR {r['cvar_final_error']:.3f} m"
    )
    if r.get("unrecoverable_episodes"):
        why = []
        if r.get("unavoidable_exit_episodes"):
            why.append(f"{r['unavoidable_exit_episodes']} had to leave the joint range after the push")
        if r.get("too_late_episodes"):
            why.append(f"{r['too_late_episodes']} could not be back at rest at the goal in time")
        if r.get("unholdable_goal_episodes"):
            why.append(f"{r['unholdable_goal_episodes']} goals cannot be held against gravity")
        line += (
            f"; {r['unrecoverable_episodes']} episodes physically unwinnable ({', '.join(why)}), success on "
            f"the rest {r['success_rate_recoverable']:.0%}"
        )
    return line


def _md_breakdowns(study: StudyResult) -> list[str]:
    lines: list[str] = []
    for pol in _mpc_policies(study):
        broken = study.breakdowns(pol)
        lines += ["", f"### Where `{pol}` breaks in the envelope (success < 95 % or a limit violation)", ""]
        if not broken:
            lines.append(
                f"Nowhere in this grid: `{pol}` has >= 95 % success and no limit violation in every cell."
            )
        lines += [_breakdown_line(r) for r in broken]
    return lines


def _stress_rows(study: StudyResult, perts: Sequence[str], pols: Sequence[str]) -> list[str]:
    lines = []
    for name in perts:
        env_levels = _levels_of(study, name, "default")
        if env_levels:
            lv = env_levels[-1]
            vals = [_success_cell(study, pol, name, lv) for pol in pols]
            lines.append(f"| {name} | {_fmt_level(lv)} *envelope* | " + " | ".join(vals) + " |")
        for lv in _levels_of(study, name, "stress"):
            vals = [_success_cell(study, pol, name, lv) for pol in pols]
            lines.append(f"| {name} | {_fmt_level(lv)} | " + " | ".join(vals) + " |")
    return lines


def _md_stress_table(study: StudyResult) -> list[str]:
    perts, pols = _perturbations_of(study, "stress"), _policies_of(study, "stress")
    if not perts:
        return []
    return [
        "",
        "## Breaking points (stress grid, success)",
        "",
        "| perturbation | level | " + " | ".join(pols) + " |",
        "|---|---|" + "---|" * len(pols),
        *_stress_rows(study, perts, pols),
    ]


def _md_stress(study: StudyResult) -> list[str]:
    from reachboom_gym.perturbations import PERTURBATIONS

    perts = _perturbations_of(study, "stress")
    if not perts:
        return []
    pols = _policies_of(study, "stress")
    lines = [
        "",
        "## Breaking points: the stress grid beyond the envelope",
        "",
        "Run for the SCP-MPC variants; the envelope's last level is repeated for reference "
        "(marked *envelope*). " + _LEGEND,
        "",
        "| perturbation | level | " + " | ".join(pols) + " |",
        "|---|---|" + "---|" * len(pols),
    ]
    lines += _stress_rows(study, perts, pols)
    lines += ["", "Where each envelope ends, and why:", ""]
    for name in perts:
        p = PERTURBATIONS.get(name)
        if p is not None and p.envelope_note:
            lines.append(f"- `{name}`: {p.envelope_note}.")
    for pol in pols:
        broken = study.breakdowns(pol, grid="stress")
        lines += ["", f"### Where `{pol}` breaks on the stress grid", ""]
        if not broken:
            lines.append(f"Nowhere: `{pol}` has >= 95 % success and no limit violation in every stress cell.")
        lines += [_breakdown_line(r) for r in broken]
    return lines


def _md_all(study: StudyResult) -> list[str]:
    lines = [
        "",
        "## All metrics",
        "",
        "Episodes by violation kind: *limit* = requested beyond the actuator limit, *range* = a joint",
        "left its range (the episode ends there), *speed* = a joint rate beyond its limit (peak ratio",
        "max |qd| / qd_max over the cell). All judged on the plant's true state (the harness's",
        "constraint-violation counts in the JSON use the observations, which sensor perturbations change).",
        "*unwinnable*: episodes no admissible input could have won (see the success table).",
        "",
        "| grid | perturbation | level | policy | success | failure rate | limit / range / speed episodes "
        "| peak speed ratio | violation steps | unwinnable | final err mean (m) | CVaR final err (m) "
        "| time to goal (s) | compute median (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for grid in ("default", "stress"):
        for name, lv in _cells_of(study, grid):
            for pol in _policies_of(study, grid):
                try:
                    r = study.row(pol, name, lv)
                except KeyError:
                    continue
                kinds = (
                    f"{r['limit_violation_episodes']} / {r.get('range_violation_episodes', '–')} / "
                    f"{r.get('speed_violation_episodes', '–')}"
                )
                peak = r.get("peak_speed_ratio")
                lines.append(
                    f"| {grid} | {name} | {_fmt_level(lv)} | {pol} | {r['success_rate']:.0%} "
                    f"| {r['failure_rate']:.0%} | {kinds} | {'–' if peak is None else f'{peak:.3f}'} "
                    f"| {r.get('true_violation_steps', r['constraint_violation_steps'])} "
                    f"| {r.get('unrecoverable_episodes', '–')} "
                    f"| {r['final_error_mean']:.4f} | {r['cvar_final_error']:.4f} "
                    f"| {r['time_to_goal_mean']:.1f} | {r['compute_ms_median']:.2f} |"
                )
    return lines


def study_summary_markdown(
    study: StudyResult,
    figures: Sequence[Path] = (),
    rel_to: Path | None = None,
    full_report: str | None = None,
) -> str:
    """The compact report for the README: envelope success table, the SCP-MPC target, breaking points.

    Headings are one level down (``###``), figure links relative to ``rel_to``.
    """
    cfg = study.config
    lines = [
        f"{cfg.goals} seeded goals per cell on `{cfg.env_id}` `{dict(cfg.env_kwargs)}`; "
        f"{len(study.rows)} cells. Generated by `scripts/robustness.py`"
        + (f"; the full report with every metric: [{full_report}]({full_report})." if full_report else "."),
    ]
    for grid, what in (("default", "Envelope (default grid)"), ("stress", "Stress grid")):
        span = _wall_span(study, grid)
        n = sum(1 for r in study.rows if _in(r, grid))
        if span is not None and n:
            lines.append(f"{what}: {n} cells in {span:.0f} s of wall time on {os.cpu_count()} cores.")
    body = _md_success(study) + _md_target(study) + _md_safety(study) + _md_stress_table(study)
    lines += [ln.replace("## ", "### ", 1) if ln.startswith("## ") else ln for ln in body]
    keep = ("robustness_success", "robustness_breaking_points")
    figs = [f for f in figures if Path(f).stem in keep]
    if figs:
        lines.append("")
        for f in figs:
            rel = os.path.relpath(f, rel_to) if rel_to is not None else str(f)
            lines.append(f"![{Path(f).stem}]({rel})")
    return "\n".join(lines) + "\n"


def study_markdown(
    study: StudyResult,
    figures: Sequence[Path] = (),
    rel_to: Path | None = None,
    wall_time_s: float | None = None,
) -> str:
    """The markdown report: setup, the perturbations, a success table, the MPC verdict, all metrics."""
    lines = (
        _md_header(study, wall_time_s)
        + _md_success(study)
        + _md_target(study)
        + _md_safety(study)
        + _md_breakdowns(study)
    )
    lines += _md_stress(study)
    if figures:
        lines += ["", "## Figures", ""]
        for f in figures:
            rel = os.path.relpath(f, rel_to) if rel_to is not None else str(f)
            lines.append(f"![{Path(f).stem}]({rel})")
    return "\n".join(lines + _md_all(study)) + "\n"
