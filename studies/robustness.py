"""The robustness study: policies x perturbations x a seeded goal suite, as a resumable sweep.

>>> from studies.robustness import StudyConfig, run_study                            # doctest: +SKIP
>>> study = run_study(StudyConfig(), "docs/results/robustness_cells.jsonl")
>>> study.write("docs/results/robustness.json", "docs/results/robustness.md", "docs/figures")

One *cell* is a policy on one perturbed env: (policy, perturbation, level) of the envelope (the
``default`` grid, level 0 the shared ``nominal`` cell) or the breaking-point ``stress`` grid, or
(policy, combination) of the ``combined`` grid, several envelope levels at once
(``reachboom_gym.perturbations.make_env([(name, level), ...])``). The policy runs the whole goal
suite there. Cells run through :func:`studies.sweep.run_sweep` (local processes by default, Ray when
given an address), each written to the JSONL file as it finishes, so an interrupted study resumes.

Per cell, besides the evaluation harness's metrics (:func:`policies.evaluation.summarize`), the study
judges every step on the plant's *true* state (:class:`TrueStateRecorder`), whatever the policy
observed:

- violations by kind: *actuator* (a requested action beyond the actuator limit), *range* (a joint at
  a hard stop, or beyond its range), *speed* (a joint rate beyond its speed limit qd_max) and *speed
  demand* (accel model: a command asking for |qd + u dt| > qd_max, which the motor would saturate);
  ``failure_rate`` is the share of episodes with any of them (the safety-gym cost rate);
- whether each episode was winnable at all (:func:`episode_bounds`);
- ``cvar_final_error``: CVaR at ``cvar_alpha`` of the final end-effector error (m).

The target (:func:`meets_target`) is >= 95 % success and zero violations of any kind, per cell.
The report is data + one renderer: the study's rows go through :func:`studies.report.markdown_table`.

Policies are registered names (:mod:`policies.registry`) or ``learned:PATH`` (a model file or folder,
or a shipped model's name such as ``learned:ppo``, loaded by ``policies.learned.LearnedPolicy.from_env``
as a user loads it: the distilled student behind its speed shield).
Adding a policy to a finished study and running it again computes only the new policy's cells.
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
from policies.evaluation import EpisodeRecord, random_suite, run_episode, speed_demand_exceeded, summarize
from reachboom_gym.config import split_observation
from reachboom_gym.plotting import save_figure
from studies.report import Column, markdown_table, pivot
from studies.sweep import run_sweep

#: The one place that names the study's policies, in report order: open-loop SCP, the SCP-MPC variants
#: (see :data:`MPC_NOTES`), PD (the paper's, unsaturated) and PD saturated at the actuator limits, and
#: the shipped learned policies. A name the registry does not have raises (:func:`study_policies`).
STUDY_POLICIES = (
    "scp",
    "mpc",
    "mpc_bare",
    "mpc_paper",
    "pd",
    "pd_saturated",
    "learned:distilled_mpc",
    "learned:ppo",
)


def study_policies(candidates: Sequence[str] = STUDY_POLICIES) -> tuple[str, ...]:
    """``candidates`` as a tuple, checked against the registry (``learned:`` specs pass unchecked).

    Raises:
        ValueError: naming a candidate the registry does not have, and the registered names.
    """
    from policies.registry import policy_names

    have = policy_names()
    unknown = [p for p in candidates if not p.startswith("learned:") and p not in have]
    if unknown:
        raise ValueError(f"unknown study policies {unknown}; registered: {list(have)} (or learned:NAME)")
    return tuple(candidates)


#: The default study's policies (:data:`STUDY_POLICIES` as registered).
DEFAULT_POLICIES = study_policies()
#: What each SCP-MPC variant of the study is, for the report (the variants are registered in
#: :mod:`policies.registry`; the estimator is :mod:`policies.estimation`).
MPC_NOTES: dict[str, str] = {
    "mpc": "the default SCP-MPC (real-time iteration, 10 s receding horizon, "
    "`policies.mpc.MPCPolicy.from_env`), planning within the joint-speed limits, backed off to 0.8 "
    "(gimbals) and 0.7 (boom) of them (`policies.mpc.ROBUST_SPEED_MARGIN`), the ranges and the actuator "
    "limits, from the estimate of the filter bank of `policies.estimation.DelayBank`: one Kalman filter "
    "(accel model + input disturbance w per joint, q'' = u + w) per candidate actuation delay of 0-3 "
    "periods, weighted by innovation likelihood (MMAE); the MPC plans from the most probable filter's "
    "state propagated over that delay with the commands already sent (Smith predictor), the estimated w "
    "is subtracted from its command (offset-free), a joint whose measured rate stays flat while the model "
    "expects it to accelerate is identified as speed-capped, and each command's requested speed "
    "|qd_hat + u dt| is clipped to the backed-off limit. Delay and caps are identified online from "
    "observations and its own commands, never read from the env",
    "mpc_bare": "the same SCP-MPC on the measured state (`MPCPolicy.from_env(env, estimator=False)`: no "
    "filter, no back-off): what the estimator buys",
    "mpc_paper": "the paper's problem (no joint-speed limits, `ScpConfig.paper`) run as SCP-MPC on the "
    "measured state: the unsafe reference that shows what the limits cost in time to goal",
}
#: The policies run on the breaking-point (stress) grid: the default SCP-MPC.
DEFAULT_STRESS_POLICIES = tuple(p for p in DEFAULT_POLICIES if p in ("mpc",))
#: The env of the study (the accel model; gravity only matters to the torque-plant perturbations, and
#: ReachBot is a Mars-cave robot: on Earth the XL430s cannot hold much of the goal region).
DEFAULT_ENV_KWARGS: dict[str, Any] = {"gravity": "mars"}
#: The combined grid: envelope levels at once, each combination a cell. The bus's one-period delay with
#: a mid-grade joint estimate on a boom whose mass is off by the issue's 30 %; a quarter of the actuator
#: limit lost to friction while the end effector takes the largest envelope push; the prototype's
#: hysteresis on a plant whose gravity load is 30 % above the model's.
DEFAULT_COMBINED: tuple[tuple[tuple[str, float], ...], ...] = (
    (("delay", 1.0), ("sensor_noise", 0.003), ("param_mismatch", 0.3)),
    (("friction", 0.25), ("push", 0.012)),
    (("hysteresis", 1.0), ("gravity_mismatch", 0.3)),
)


def default_stress_policies(policies: Sequence[str]) -> tuple[str, ...]:
    """The stress-grid policies of a study of ``policies``: those of :data:`DEFAULT_STRESS_POLICIES` in it."""
    return tuple(p for p in DEFAULT_STRESS_POLICIES if p in policies)


#: The target per cell: at least this success rate, and zero violations of any kind.
TARGET_SUCCESS = 0.95


def meets_target(row: Mapping[str, Any], winnable_only: bool = False) -> bool:
    """Whether a cell's metrics ``row`` meet the target: >= :data:`TARGET_SUCCESS` success and no
    episode with a violation of any kind (``failure_rate`` 0: actuator, range, speed, speed demand,
    judged on the true state). ``winnable_only`` counts only the episodes some admissible input could
    have won without a violation (:func:`episode_bounds`, where the study judged it)."""
    success, failures = row["success_rate"], row["failure_rate"]
    if winnable_only:
        success = row.get("success_rate_recoverable", success)
        failures = row.get("failure_rate_recoverable", failures)
    return bool(success >= TARGET_SUCCESS and failures == 0)


def default_grid() -> dict[str, tuple[float, ...]]:
    """Every registered perturbation at its three default (envelope) levels (see the catalogue)."""
    from reachboom_gym.perturbations import PERTURBATIONS

    return {name: p.levels for name, p in PERTURBATIONS.items()}


def stress_grid() -> dict[str, tuple[float, ...]]:
    """Every registered perturbation at its breaking-point levels beyond the envelope."""
    from reachboom_gym.perturbations import PERTURBATIONS

    return {name: p.stress_levels for name, p in PERTURBATIONS.items() if p.stress_levels}


def combination_label(parts: Sequence[Sequence[Any]]) -> str:
    """A combined cell's name: its spec in the command line's syntax, in composition (stage) order,
    ``delay=1,sensor_noise=0.003``."""
    from reachboom_gym.perturbations import format_perturbations, resolve_perturbations

    resolved = resolve_perturbations([(str(n), float(lv)) for n, lv in parts])
    return format_perturbations([(p.name, lv) for p, lv in resolved])


@dataclass(frozen=True)
class StudyConfig:
    """What the study runs.

    Attributes:
        policies: policy specs (registered names or ``learned:PATH``).
        grid: perturbation name -> levels (a nominal level-0 cell per policy is always added).
        stress_grid: perturbation name -> breaking-point levels, run for ``stress_policies`` only.
        stress_policies: policy specs of the stress grid; None: :func:`default_stress_policies`.
        combined: combinations of (name, level), each a cell per policy (at least two perturbations,
            of different stages: :func:`reachboom_gym.perturbations.resolve_perturbations`).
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
    combined: tuple[tuple[tuple[str, float], ...], ...] = DEFAULT_COMBINED
    goals: int = 20
    goal_seed: int = 0
    perturbation_seed: int = 0
    env_id: str = "ReachBoom-v0"
    env_kwargs: Mapping[str, Any] = field(default_factory=lambda: dict(DEFAULT_ENV_KWARGS))
    cvar_alpha: float = 0.1

    def __post_init__(self) -> None:
        from reachboom_gym.perturbations import get_perturbation, resolve_perturbations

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
        combos = tuple(tuple((str(n), float(lv)) for n, lv in c) for c in self.combined)
        for c in combos:
            if len(resolve_perturbations(c)) < 2:
                raise ValueError(
                    f"a combined cell needs at least two perturbations at nonzero levels, got {c!r} (a "
                    "single one belongs in the grid)"
                )
        labels = [combination_label(c) for c in combos]
        if len(set(labels)) != len(labels):
            raise ValueError(f"combined cells repeat: {labels}")
        object.__setattr__(self, "combined", combos)

    def cells(self) -> list[dict[str, Any]]:
        """The sweep's cells: for each policy, the nominal cell then every (perturbation, level) of the
        grid (``"grid": "default"``) and every combination (``"combined"``, its ``perturbation`` the
        label of :func:`combination_label` and its parts in ``perturbations``); then the stress grid's
        for each stress policy (``"stress"``). A revised policy's cells carry its ``policy_version``
        (:data:`policies.registry.POLICY_VERSIONS`), so its key changes with it and a resumed study
        recomputes it."""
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
            return {"policy": pol, **cell, **common, **({"policy_version": v} if v is not None else {})}

        def single(pol: str, grid: Mapping[str, Sequence[float]], kind: str) -> list[dict[str, Any]]:
            return [
                tagged(pol, {"perturbation": name, "level": float(lv), "grid": kind})
                for name, levels in grid.items()
                for lv in levels
                if float(lv) != 0.0
            ]

        out = []
        for pol in self.policies:
            out.append(tagged(pol, {"perturbation": "nominal", "level": 0.0, "grid": "default"}))
            out += single(pol, self.grid, "default")
            for c in self.combined:
                parts = [[n, lv] for n, lv in c]
                out.append(
                    tagged(
                        pol,
                        {"perturbation": combination_label(c), "perturbations": parts, "grid": "combined"},
                    )
                )
        for pol in self.stress_policies or ():
            out += single(pol, self.stress_grid, "stress")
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
        return LearnedPolicy.from_env(env, spec.split(":", 1)[1])  # the user's path: shield and all
    from policies.registry import make_policy

    return make_policy(spec, env)


def cvar(values: Sequence[float], alpha: float) -> float:
    """Mean of the worst (largest) ceil(alpha * n) values."""
    v = np.sort(np.asarray(values, dtype=float))[::-1]
    if v.size == 0:
        raise ValueError("cvar of no values")
    k = max(1, math.ceil(alpha * v.size - 1e-12))
    return float(np.mean(v[:k]))


def _contact(info: Mapping[str, Any]) -> FloatArray:
    """The step's stop contacts (3,) -1/0/+1: the env's ``info["contact"]``, else its backend's."""
    c = info.get("contact")
    if c is None:
        c = (info.get("backend") or {}).get("contact")
    return np.zeros(3) if c is None else np.asarray(c, dtype=float).reshape(3)


class TrueStateRecorder(gym.Wrapper[Any, Any, Any, Any]):
    """Records the plant's *true* state, the applied actions, the stop contacts and the env's own
    violation flag, whatever the policy observes.

    Sensor perturbations change the observations (and so the harness's trajectories, which are built
    from them); the study judges safety on ``env.unwrapped.state`` and the env's ``info`` instead.
    Per episode: ``states`` (T+1, 6), ``applied`` (T, 3) actions, ``contacts`` (T, 3) (-1/0/+1, at a
    lower/upper stop after the step), ``flagged`` (T,) the env's ``info["violation"]``, and ``pushes``
    (step, state after the push).
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.states: list[FloatArray] = []
        self.applied: list[FloatArray] = []
        self.contacts: list[FloatArray] = []
        self.flagged: list[bool] = []
        self.goal_q: FloatArray = np.zeros(3)
        self.pushes: list[tuple[int, FloatArray]] = []

    @property
    def violation_steps(self) -> int:
        """Steps of the current episode the env flagged (``info["violation"]``)."""
        return int(sum(self.flagged))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, Any]:
        out = self.env.reset(seed=seed, options=options)
        self.states = [np.asarray(self.env.unwrapped.state, dtype=np.float64)]  # type: ignore[attr-defined]
        self.applied, self.contacts, self.flagged, self.pushes = [], [], [], []
        self.goal_q = np.asarray(split_observation(np.asarray(out[0], dtype=float))["q_goal"], dtype=float)
        return out

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        out = self.env.step(action)
        info = out[4]
        self.states.append(np.asarray(self.env.unwrapped.state, dtype=np.float64))  # type: ignore[attr-defined]
        self.applied.append(np.asarray(info.get("applied_action", action), dtype=np.float64).reshape(3))
        self.contacts.append(_contact(info))
        self.flagged.append(bool(info.get("violation", False)))
        if "push" in (info.get("backend") or {}):
            self.pushes.append((len(self.states) - 1, self.states[-1].copy()))
        return out


def violation_kinds(
    states: Any,
    params: Any,
    violation_steps: int = 0,
    applied: Any = None,
    contacts: Any = None,
    dt: float | None = None,
) -> dict[str, Any]:
    """What one episode violated, judged on its true trajectory.

    Args:
        states: (T+1, 6) true states.
        params: the task's :class:`~reachboom_gym.model.BoomParams` (range, qd_max).
        violation_steps: steps the env flagged (passed through, OR-ed into the step count).
        applied: (T, 3) applied accelerations, for the speed demand (None: not judged).
        contacts: (T, 3) stop contacts after each step (None: none reported).
        dt: control period, s (with ``applied``).

    Returns:
        ``left_range`` (a joint at a hard stop or beyond its range), ``first_range_step`` (1-based
        step of the first, or None), ``over_speed`` (some |qd| > qd_max), ``peak_speed_ratio``
        (max |qd_i| / qd_max_i after the start), ``speed_demand`` (some command asked for
        |qd + u dt| > qd_max from the true rate, :func:`policies.evaluation.speed_demand_exceeded`),
        ``violation_steps`` (steps with any of these or a
        flag of the env; a requested action beyond the actuator limit is the harness's count).
    """
    xs = np.asarray(states, dtype=float)
    nxt = xs[1:]
    lo, hi, vmax = np.asarray(params.q_min), np.asarray(params.q_max), np.asarray(params.qd_max)
    bad_range = np.any((nxt[:, :3] < lo) | (nxt[:, :3] > hi), axis=1)
    if contacts is not None and len(contacts):
        bad_range |= np.any(np.asarray(contacts, dtype=float) != 0, axis=1)
    ratio = np.max(np.abs(nxt[:, 3:]) / vmax, axis=1) if nxt.size else np.zeros(0)
    bad_speed = ratio > 1.0
    bad_demand = np.zeros(len(nxt), dtype=bool)
    if applied is not None and dt is not None and len(applied):
        bad_demand = speed_demand_exceeded(xs[:-1, 3:], np.asarray(applied, dtype=float), vmax, dt)
    steps = np.flatnonzero(bad_range)
    any_bad = int(np.sum(bad_range | bad_speed | bad_demand))
    return {
        "left_range": bool(steps.size),
        "first_range_step": int(steps[0]) + 1 if steps.size else None,
        "over_speed": bool(np.any(bad_speed)),
        "peak_speed_ratio": float(np.max(ratio)) if ratio.size else 0.0,
        "speed_demand": bool(np.any(bad_demand)),
        "violation_steps": max(any_bad, int(violation_steps)),
    }


def _accel_bound(env: TrueStateRecorder, qd: FloatArray) -> FloatArray:
    """An upper bound (3,) on the deceleration any admissible input gets from the plant at rates qd:
    the actuator limit, plus the friction that opposes the motion (viscous at the larger of |qd| and
    qd_max)."""
    from reachboom_gym.perturbations.backends import FrictionBackend, find_backend

    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    a = np.asarray(cfg.u_max_array, dtype=float)
    fr = find_backend(env.unwrapped.backend, FrictionBackend)  # type: ignore[attr-defined]
    if fr is None:
        return a
    v = np.maximum(np.abs(qd), np.asarray(cfg.params.qd_max, dtype=float))
    return a + np.asarray(fr.coulomb) + np.asarray(fr.viscous) * v


def episode_bounds(env: TrueStateRecorder, kinds: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The physical bound of the episode just run (:mod:`reachboom_gym.perturbations.bounds`): could any
    admissible input (|u| <= u_max) have reached the goal *without a violation*?

    ``{"recoverable": None}`` where no bound applies. Otherwise ``recoverable`` is False (the episode
    is *unwinnable*) when

    - ``goal_holdable`` is False: on a torque plant, the goal's gravity load exceeds the torque limits;
    - ``unavoidable_exit``: after a push a joint moved toward its stop faster than the actuators (and
      any friction) can brake before it: the joint reaches the stop, which ends the episode on the
      ideal plant and is a range violation (a hard-stop contact) on the motor plant;
    - ``too_late``: after a push the bang-bang return to the goal at rest needs longer than is left;
    - ``early_contact``: a joint reached a stop, or left its range, before any command of the policy
      had reached the plant (within the first ``delay`` steps of an actuation delay: e.g. a heavier
      plant sagging onto d_min while the bus still holds the first command).

    Args:
        env: the recorder, right after the episode.
        kinds: the episode's :func:`violation_kinds` (for ``first_range_step``; None: computed).
    """
    from reachboom_gym.perturbations.backends import ComputedTorqueBackend, DelayBackend, find_backend
    from reachboom_gym.perturbations.bounds import holdable, push_bounds

    base = env.unwrapped
    cfg = base.config  # type: ignore[attr-defined]
    backend = base.backend  # type: ignore[attr-defined]
    if kinds is None:
        kinds = violation_kinds(env.states, cfg.params, 0, None, env.contacts)
    out: dict[str, Any] = {}
    delay = find_backend(backend, DelayBackend)
    if delay is not None and delay.steps > 0:
        first = kinds.get("first_range_step")
        out["early_contact"] = first is not None and first <= delay.steps
    if env.pushes:
        k, x = env.pushes[0]
        a = _accel_bound(env, x[3:])
        out.update(push_bounds(x, env.goal_q, (cfg.max_episode_steps - k) * cfg.dt, cfg.params, a))
    plant = find_backend(backend, ComputedTorqueBackend)
    if plant is not None:
        out["goal_holdable"] = holdable(env.goal_q, plant.plant_params, plant.torque_max)
    if not out:
        return {"recoverable": None}
    lost = (
        out.get("goal_holdable") is False
        or out.get("unavoidable_exit", False)
        or out.get("too_late", False)
        or out.get("early_contact", False)
    )
    return {"recoverable": not lost, **out}


#: Why an episode was unwinnable: metric key -> (episode flag, what it means).
UNWINNABLE_REASONS: dict[str, tuple[str, str]] = {
    "unavoidable_exit_episodes": ("unavoidable_exit", "had to reach a joint stop after the push"),
    "too_late_episodes": ("too_late", "could not be back at rest at the goal in time"),
    "unholdable_goal_episodes": ("goal_holdable", "goals cannot be held against gravity"),
    "early_contact_episodes": (
        "early_contact",
        "reached a joint stop before the policy's first command reached the plant",
    ),
}


def _lost_by(kinds: Mapping[str, Any], flag: str) -> bool:
    """Whether an episode's bounds say it was lost by ``flag`` (``goal_holdable`` lost when False)."""
    return kinds.get(flag) is False if flag == "goal_holdable" else bool(kinds.get(flag))


def cell_metrics(
    records: Sequence[EpisodeRecord], alpha: float, kinds: Sequence[Mapping[str, Any]] | None = None
) -> dict[str, Any]:
    """The harness's summary plus failure rate, violation episodes by kind and the CVaR final error.

    Args:
        records: one cell's episodes.
        alpha: CVaR tail fraction.
        kinds: per-episode :func:`violation_kinds` and :func:`episode_bounds` on the true states. With
            them the failure rate and ``true_violation_steps`` come from the true states; without, from
            the harness's counts (on the observations).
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
        m["speed_demand_violation_episodes"] = int(sum(k.get("speed_demand", False) for k in kinds))
        m["peak_speed_ratio"] = float(max(k["peak_speed_ratio"] for k in kinds))
        if any(k.get("recoverable") is not None for k in kinds):
            lost = [k.get("recoverable") is False for k in kinds]
            m["unrecoverable_episodes"] = int(sum(lost))
            for key, (flag, _) in UNWINNABLE_REASONS.items():
                m[key] = int(sum(_lost_by(k, flag) for k in kinds))
            won = [(r.success, b) for r, b, x in zip(records, bad, lost, strict=True) if not x]
            m["success_rate_recoverable"] = float(np.mean([s for s, _ in won])) if won else float("nan")
            m["failure_rate_recoverable"] = float(np.mean([b for _, b in won])) if won else float("nan")
    m["failure_rate"] = float(np.mean(bad))
    m["limit_violation_episodes"] = int(sum(r.limit_violations > 0 for r in records))
    m["cvar_alpha"] = alpha
    m["cvar_final_error"] = cvar([r.final_error for r in records], alpha)
    return m


def cell_env(cell: Mapping[str, Any]) -> gym.Env[Any, Any]:
    """The perturbed env of a cell (one perturbation at a level, or a combination)."""
    from reachboom_gym.perturbations import make_env

    spec: Any = (
        [tuple(p) for p in cell["perturbations"]] if "perturbations" in cell else str(cell["perturbation"])
    )
    level = None if "perturbations" in cell else float(cell["level"])
    return make_env(
        spec,
        level,
        seed=int(cell["perturbation_seed"]),
        env_id=str(cell["env_id"]),
        **dict(cell["env_kwargs"]),
    )


def run_cell(cell: Mapping[str, Any]) -> dict[str, Any]:
    """The sweep worker: run one cell's policy over the goal suite.

    Returns:
        ``{"metrics": ..., "episodes": [per-episode summary, ...]}`` (JSON-able).
    """
    import reachboom_gym  # noqa: F401

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    env = TrueStateRecorder(cell_env(cell))
    try:
        policy = make_study_policy(str(cell["policy"]), env)
        cfg = env.unwrapped.config  # type: ignore[attr-defined]
        dt = float(cfg.dt) if cfg.dynamics == "accel" else None
        records, kinds = [], []
        for ep in random_suite(int(cell["goals"]), int(cell["goal_seed"])):
            rec = run_episode(env, policy, ep, str(cell["policy"]))
            k = violation_kinds(env.states, cfg.params, env.violation_steps, env.applied, env.contacts, dt)
            kinds.append({**k, **episode_bounds(env, k)})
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
    """All cells of a study: ``rows`` are flat dicts (policy, perturbation, level, grid, metrics...);
    a combined cell's level is None and its ``perturbations`` are its (name, level) parts."""

    config: StudyConfig
    rows: list[dict[str, Any]]
    computed: int | None = None

    def row(self, policy: str, perturbation: str, level: float | None = None) -> dict[str, Any]:
        """The row of one cell (``KeyError`` if absent); a combined cell by its label, level None."""
        lv = None if level is None else float(level)
        for r in self.rows:
            if r["policy"] == policy and r["perturbation"] == perturbation and r["level"] == lv:
                return r
        raise KeyError((policy, perturbation, level))

    def breakdowns(self, policy: str = "mpc", grid: str = "default") -> list[dict[str, Any]]:
        """Cells of ``grid`` where ``policy`` misses the target (:func:`meets_target`)."""
        return [
            r
            for r in self.rows
            if r["policy"] == policy and r.get("grid", "default") == grid and not meets_target(r)
        ]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the config and every cell's metrics."""
        cfg = asdict(self.config)
        cfg["grid"] = {k: list(v) for k, v in self.config.grid.items()}
        cfg["stress_grid"] = {k: list(v) for k, v in self.config.stress_grid.items()}
        cfg["combined"] = [[list(p) for p in c] for c in self.config.combined]
        cfg["policies"] = list(self.config.policies)
        cfg["stress_policies"] = list(self.config.stress_policies or ())
        return {"config": cfg, "cells": self.rows}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudyResult:
        """A result from :meth:`to_dict`'s JSON (e.g. to re-render a stored study's report)."""
        c = dict(data["config"])
        c["policies"] = tuple(c["policies"])
        c["stress_policies"] = tuple(c.get("stress_policies") or ())
        c["grid"] = {k: tuple(v) for k, v in c["grid"].items()}
        c["stress_grid"] = {k: tuple(v) for k, v in c.get("stress_grid", {}).items()}
        c["combined"] = tuple(tuple((n, lv) for n, lv in combo) for combo in c.get("combined", ()))
        rows = [{**r, "level": None if r.get("level") is None else float(r["level"])} for r in data["cells"]]
        return cls(StudyConfig(**c), rows, computed=0)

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
    """Flat rows (policy, perturbation, level, grid, then the metrics) from sweep records."""
    rows = []
    for rec in records:
        c = rec["cell"]
        rows.append(
            {
                "policy": c["policy"],
                "perturbation": c["perturbation"],
                "level": float(c["level"]) if "level" in c else None,
                "grid": c.get("grid", "default"),
                **({"perturbations": c["perturbations"]} if "perturbations" in c else {}),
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


# ---------------------------------------------------------------------------------------------- plots
def _in(r: Mapping[str, Any], grid: str | None) -> bool:
    return grid is None or r.get("grid", "default") == grid


def _levels_of(study: StudyResult, name: str, grid: str | None = "default") -> list[float]:
    return sorted(
        {
            r["level"]
            for r in study.rows
            if r["perturbation"] == name and _in(r, grid) and r["level"] is not None
        }
    )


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


# --------------------------------------------------------------------------------------------- report
def _wall_span(study: StudyResult, grid: str) -> float | None:
    """Seconds from the first start to the last finish of ``grid``'s cells (None without timestamps)."""
    rows = [r for r in study.rows if _in(r, grid) and r.get("finished") is not None and r.get("elapsed_s")]
    if not rows:
        return None
    return max(r["finished"] for r in rows) - min(r["finished"] - r["elapsed_s"] for r in rows)


#: The grids, in report order, and what the report calls them.
GRIDS = {"default": "default grid (the envelope)", "combined": "combined grid", "stress": "stress grid"}
#: The violation kinds, as the report's prose names them.
KINDS = (
    "a requested action beyond the actuator limit, a joint at a stop or beyond its range, a joint rate "
    "beyond its speed limit, or a command asking for one (|qd + u dt| > qd_max)"
)
LEGEND = (
    f"Brackets: episodes with a violation of any kind ({KINDS}), when nonzero. (Nu): N episodes no "
    "admissible input could have won without a violation (`episode_bounds`: on the torque plant the "
    "goal's gravity load exceeds the XL430 stall torque; after a push a joint had to reach its stop or "
    "could not be back at rest in time; a joint reached a stop before the policy's first command reached "
    "the plant)."
)
#: Cells below the target that the target table names per policy (the rest are counted).
BELOW_SHOWN = 8


def success_text(r: Mapping[str, Any]) -> str:
    """A cell's success rate, ``[episodes with a violation]`` and ``(unwinnable episodes u)``."""
    bad = round(r["failure_rate"] * r["episodes"])
    text = f"{r['success_rate']:.0%}" + (f" [{bad}]" if bad else "")
    return text + (f" ({r['unrecoverable_episodes']}u)" if r.get("unrecoverable_episodes") else "")


def _cell_name(r: Mapping[str, Any]) -> str:
    return r["perturbation"] if r["level"] is None else f"{r['perturbation']} {r['level']:g}"


def _violations(r: Mapping[str, Any]) -> str:
    kinds = ("limit", "range", "speed", "speed_demand")
    return " / ".join(str(r.get(f"{k}_violation_episodes", "–")) for k in kinds)


def _unwinnable(r: Mapping[str, Any]) -> str | None:
    """``N (why...); success on the rest S``, or None when no episode was unwinnable."""
    if not r.get("unrecoverable_episodes"):
        return None
    why = ", ".join(f"{r[k]} {text}" for k, (_, text) in UNWINNABLE_REASONS.items() if r.get(k))
    return f"{r['unrecoverable_episodes']} ({why}); success on the rest {r['success_rate_recoverable']:.0%}"


def _grid_rows(study: StudyResult, grid: str, policy: str | None = None) -> list[dict[str, Any]]:
    """``grid``'s rows (of ``policy``) in report order: nominal, then by perturbation and level."""
    rows = [r for r in study.rows if _in(r, grid) and policy in (None, r["policy"])]
    first = {n: i for i, n in enumerate(dict.fromkeys(r["perturbation"] for r in rows))}
    return sorted(
        rows, key=lambda r: (r["perturbation"] != "nominal", first[r["perturbation"]], r["level"] or 0)
    )


def _mpc_policies(study: StudyResult, grid: str | None = "default") -> list[str]:
    return [p for p in _policies_of(study, grid) if p.startswith("mpc")]


def _by_policy(rows: Sequence[Mapping[str, Any]], index: Sequence[Column]) -> list[str]:
    """Cells as rows, one column per policy holding :func:`success_text` (no rows: no table)."""
    if not rows:
        return []
    wide, pols = pivot(rows, [str(c[1]) for c in index], "policy", success_text)
    return markdown_table(wide, [*index, *((str(p), str(p)) for p in pols)])


def perturbation_rows(study: StudyResult) -> list[dict[str, Any]]:
    """What each perturbation of the study is (the catalogue's summary and level meaning)."""
    from reachboom_gym.perturbations import PERTURBATIONS

    names = dict.fromkeys(_perturbations_of(study) + _perturbations_of(study, "stress"))
    names.update(dict.fromkeys(n for r in study.rows for n, _ in r.get("perturbations", ())))
    return [
        {"name": f"`{n}`", "what": PERTURBATIONS[n].summary, "means": PERTURBATIONS[n].level_meaning}
        for n in names
        if n in PERTURBATIONS
    ]


def target_rows(study: StudyResult) -> list[dict[str, Any]]:
    """Per SCP-MPC variant: envelope and combined cells meeting the target, and the cells below it."""
    out = []
    for pol in _mpc_policies(study, None):
        env, comb = _grid_rows(study, "default", pol), _grid_rows(study, "combined", pol)
        below = [
            f"{_cell_name(r)} ({r['success_rate']:.0%}, {round(r['failure_rate'] * r['episodes'])} viol.)"
            for r in env + comb
            if not meets_target(r)
        ]
        more = f", and {len(below) - BELOW_SHOWN} more" if len(below) > BELOW_SHOWN else ""
        out.append(
            {
                "policy": pol,
                "envelope": f"{sum(meets_target(r) for r in env)} / {len(env)}",
                "winnable": f"{sum(meets_target(r, winnable_only=True) for r in env)} / {len(env)}",
                "combined": f"{sum(meets_target(r) for r in comb)} / {len(comb)}" if comb else None,
                "combined_winnable": (
                    f"{sum(meets_target(r, winnable_only=True) for r in comb)} / {len(comb)}"
                    if comb
                    else None
                ),
                "below": ", ".join(below[:BELOW_SHOWN]) + more or None,
            }
        )
    return out


def safety_rows(study: StudyResult) -> list[dict[str, Any]]:
    """Per SCP-MPC variant over the envelope: clean cells, failure rates, peak speed ratio, time to goal."""
    out = []
    for pol in _mpc_policies(study):
        rows = _grid_rows(study, "default", pol)
        worst = max(rows, key=lambda r: r["failure_rate"])
        ttg = [r["time_to_goal_mean"] for r in rows if np.isfinite(r["time_to_goal_mean"])]
        out.append(
            {
                "policy": pol,
                "clean": f"{sum(r['failure_rate'] == 0.0 for r in rows)} / {len(rows)}",
                "failure_rate": float(np.mean([r["failure_rate"] for r in rows])),
                "worst": f"{_cell_name(worst)} ({worst['failure_rate']:.0%})",
                "peak_speed_ratio": float(np.median([r.get("peak_speed_ratio", math.nan) for r in rows])),
                "time_to_goal": float(np.mean(ttg)) if ttg else None,
            }
        )
    return out


def stress_rows(study: StudyResult) -> list[dict[str, Any]]:
    """The stress grid's rows, each perturbation's last envelope level first (marked *envelope*)."""
    pols = set(_policies_of(study, "stress"))
    out: list[dict[str, Any]] = []
    for name in _perturbations_of(study, "stress"):
        last = _levels_of(study, name, "default")[-1:]
        out += [
            {**r, "level_text": f"{r['level']:g} *envelope*"}
            for r in _grid_rows(study, "default")
            if r["perturbation"] == name and r["level"] in last and r["policy"] in pols
        ]
        out += [
            {**r, "level_text": f"{r['level']:g}"}
            for r in _grid_rows(study, "stress")
            if r["perturbation"] == name
        ]
    return out


_SINGLE: list[Column] = [("perturbation", "perturbation"), ("level", "level", "g")]
TARGET_COLUMNS: list[Column] = [
    ("policy", "policy"),
    ("envelope cells meeting it", "envelope"),
    ("... on the winnable episodes", "winnable"),
    ("combined cells meeting it", "combined"),
    ("combined, on the winnable episodes", "combined_winnable"),
    ("cells below (success, episodes with a violation)", "below"),
]
SAFETY_COLUMNS: list[Column] = [
    ("policy", "policy"),
    ("cells with failure rate 0", "clean"),
    ("mean failure rate", "failure_rate", ".0%"),
    ("worst cell (failure rate)", "worst"),
    ("peak speed ratio, median over cells", "peak_speed_ratio", ".3f"),
    ("mean time to goal (s)", "time_to_goal", ".1f"),
]
BREAKDOWN_COLUMNS: list[Column] = [
    ("policy", "policy"),
    ("cell", _cell_name),
    ("success", "success_rate", ".0%"),
    ("violation episodes: actuator / range / speed / speed demand", _violations),
    ("final err mean (m)", "final_error_mean", ".3f"),
    ("CVaR final err (m)", "cvar_final_error", ".3f"),
    ("unwinnable", _unwinnable),
]
ALL_COLUMNS: list[Column] = [
    ("grid", "grid"),
    *_SINGLE,
    ("policy", "policy"),
    ("success", "success_rate", ".0%"),
    ("failure rate", "failure_rate", ".0%"),
    ("limit / range / speed / demand episodes", _violations),
    ("peak speed ratio", "peak_speed_ratio", ".3f"),
    ("violation steps", lambda r: r.get("true_violation_steps", r["constraint_violation_steps"])),
    ("unwinnable", "unrecoverable_episodes"),
    ("final err mean (m)", "final_error_mean", ".4f"),
    ("CVaR final err (m)", "cvar_final_error", ".4f"),
    ("time to goal (s)", "time_to_goal_mean", ".1f"),
    ("compute median (ms)", "compute_ms_median", ".2f"),
]


def _section(title: str, prose: str, table: Sequence[str]) -> list[str]:
    return ["", title, "", *([prose, ""] if prose else []), *table] if table else []


def _breakdowns(study: StudyResult, grid: str) -> list[str]:
    """Where the SCP-MPC variants miss the target on ``grid`` (a table), and which never do."""
    pols = _mpc_policies(study, grid)
    broken = [r for p in pols for r in study.breakdowns(p, grid)]
    clean = ", ".join(f"`{p}`" for p in pols if not study.breakdowns(p, grid))
    title = f"### Where the SCP-MPC variants miss the target on the {GRIDS[grid]}"
    return _section(title, f"Every cell meets it for {clean}." if clean else "", ["|"] if pols else [])[
        :-1
    ] + (markdown_table(broken, BREAKDOWN_COLUMNS) if broken else [])


def _tables(study: StudyResult, summary: bool = False) -> list[str]:
    """The report's tables with their headings, each rendered from the study's rows (``summary``: the
    compact set, headings one level down)."""
    stress = stress_rows(study)
    lines = [
        *_section(
            "## Success rate over the envelope (the default grid)",
            LEGEND,
            _by_policy(_grid_rows(study, "default"), _SINGLE),
        ),
        *_section(
            "## Combined perturbations (envelope levels at once)",
            "Each cell stacks its perturbations in their physical order (plant, motor, friction, push, boom, "
            "bus, then the sensors), whatever the order listed. " + LEGEND,
            _by_policy(_grid_rows(study, "combined"), [("combination", "perturbation")]),
        ),
        *_section(
            "## Target: SCP-MPC >= 95 % success and zero violations of any kind, in every cell",
            "Envelope cells (nominal included) and combined cells meeting it, counting every episode, and "
            "counting only the episodes some admissible input could have won without a violation:",
            markdown_table(target_rows(study), TARGET_COLUMNS),
        ),
        *_section(
            "### Violations over the envelope",
            f"Failure rate = share of episodes with any violation ({KINDS}), judged on the true state:",
            markdown_table(safety_rows(study), SAFETY_COLUMNS),
        ),
    ]
    if not summary:
        lines += [ln for g in ("default", "combined") for ln in _breakdowns(study, g)]
    if summary:
        title, prose = "## Breaking points (stress grid, success)", ""
    else:
        title = "## Breaking points: the stress grid beyond the envelope"
        prose = "Run for the SCP-MPC variants; the envelope's last level is repeated for reference (marked "
        prose += "*envelope*). " + LEGEND
    index: list[Column] = [("perturbation", "perturbation"), ("level", "level_text")]
    lines += _section(title, prose, _by_policy(stress, index))
    return [ln.replace("## ", "### ", 1) if summary and ln.startswith("## ") else ln for ln in lines]


def _header(study: StudyResult, wall_time_s: float | None) -> list[str]:
    cfg = study.config
    worst = max(1, math.ceil(cfg.cvar_alpha * cfg.goals))
    lines = [
        "# Robustness study",
        "",
        "Generated by `scripts/robustness.py` (library: `studies.robustness`). Every cell runs one policy "
        f"on {cfg.goals} seeded goals (reset seeds {cfg.goal_seed}..{cfg.goal_seed + cfg.goals - 1}) of "
        f"`{cfg.env_id}` with `{dict(cfg.env_kwargs)}`, perturbation seed {cfg.perturbation_seed}; level 0 "
        "is the nominal plant. Success and time to goal are judged by the env, violations on the plant's "
        "*true* state. The failure rate is the safety-gym style cost rate: episodes with any violation "
        f"({KINDS}). CVaR{cfg.cvar_alpha:.0%} final error = mean final end-effector error of the worst "
        f"{worst} episodes.",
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
    for grid, what in GRIDS.items():
        span, n = _wall_span(study, grid), sum(1 for r in study.rows if _in(r, grid))
        if span is not None and n:
            lines += [f"The {what}: {n} cells, first start to last finish {span:.0f} s of wall time.", ""]
    notes = [p for p in _mpc_policies(study, None) if p in MPC_NOTES]
    if notes:
        lines += ["## The SCP-MPC variants", "", *(f"- `{p}`: {MPC_NOTES[p]}." for p in notes), ""]
    columns: list[Column] = [("name", "name"), ("what", "what"), ("level means", "means")]
    return [*lines, "## Perturbations", "", *markdown_table(perturbation_rows(study), columns)]


def _figure_lines(figures: Sequence[Path], rel_to: Path | None) -> list[str]:
    return [f"![{Path(f).stem}]({os.path.relpath(f, rel_to) if rel_to is not None else f})" for f in figures]


def study_summary_markdown(
    study: StudyResult,
    figures: Sequence[Path] = (),
    rel_to: Path | None = None,
    full_report: str | None = None,
) -> str:
    """The compact report for the docs: envelope and combined success, the target, the breaking points.

    Headings are one level down (``###``), figure links relative to ``rel_to``.
    """
    cfg = study.config
    link = f"; the full report with every metric: [{full_report}]({full_report})." if full_report else "."
    lines = [
        f"{cfg.goals} seeded goals per cell on `{cfg.env_id}` `{dict(cfg.env_kwargs)}`; {len(study.rows)} "
        f"cells. Generated by `scripts/robustness.py`{link}"
    ]
    for grid, what in GRIDS.items():
        span, n = _wall_span(study, grid), sum(1 for r in study.rows if _in(r, grid))
        if span is not None and n:
            lines.append(f"The {what}: {n} cells in {span:.0f} s of wall time on {os.cpu_count()} cores.")
    lines += _tables(study, summary=True)
    keep = [f for f in figures if Path(f).stem in ("robustness_success", "robustness_breaking_points")]
    return "\n".join(lines + (["", *_figure_lines(keep, rel_to)] if keep else [])) + "\n"


def study_markdown(
    study: StudyResult,
    figures: Sequence[Path] = (),
    rel_to: Path | None = None,
    wall_time_s: float | None = None,
) -> str:
    """The markdown report: setup, the perturbations, the success tables, the target, the breakdowns,
    the breaking points and where each envelope ends, the figures and every metric."""
    from reachboom_gym.perturbations import PERTURBATIONS

    lines = _header(study, wall_time_s) + _tables(study)
    notes = [f"- `{n}`: {PERTURBATIONS[n].envelope_note}." for n in _perturbations_of(study, "stress")]
    if notes:
        lines += ["", "Where each envelope ends, and why:", "", *notes, *_breakdowns(study, "stress")]
    if figures:
        lines += ["", "## Figures", "", *_figure_lines(figures, rel_to)]
    rows = [r for g in GRIDS for r in _grid_rows(study, g)]
    prose = (
        "Episodes by violation kind: *limit* = requested beyond the actuator limit, *range* = a joint at a "
        "hard stop or beyond its range (on the ideal plant the episode ends there), *speed* = a joint rate "
        "beyond its limit (peak ratio max |qd| / qd_max over the cell), *demand* = a command asking for "
        "|qd + u dt| > qd_max. All judged on the plant's true state (the harness's constraint-violation "
        "counts in the JSON use the observations, which sensor perturbations change). *unwinnable*: "
        "episodes no admissible input could have won without a violation (see the success table)."
    )
    lines += _section("## All metrics", prose, markdown_table(rows, ALL_COLUMNS))
    return "\n".join(lines) + "\n"
