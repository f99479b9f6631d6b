"""Results of the learned policies against SCP-MPC: the held-out table, training costs and curves.

:func:`evaluate_learned` runs the shipped models (``policies/models/<name>/``) and the baselines
through the shared evaluation harness (:func:`policies.evaluation.evaluate`) on a held-out seeded goal
suite; :func:`write_report` writes the harness table plus the training wall time and env steps of each
model, the comparisons the targets ask for (distilled vs MPC effort and compute), JSON, and PNG curves
(validation success vs env steps for the RL runs; vs teacher labels for the distillation).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from policies.evaluation import EpisodeRecord, EvaluationReport, evaluate, random_suite
from policies.learned import MODELS_DIR, LearnedPolicy
from reachboom_gym.plotting import save_figure
from studies.report import Column, markdown_table

#: First reset seed of the held-out test suite (training used other seeds; see studies.training and
#: studies.distill for theirs).
TEST_SUITE_SEED = 500_000
#: Shipped models in table order.
SHIPPED = ("sac", "sac_her", "ppo", "distilled_mpc")
#: Table suffix of an RL model run behind the speed shield.
SHIELD_SUFFIX = "+shield"
#: Baselines from the policy registry.
BASELINES = ("mpc", "pd_saturated")


def available_models(names: Sequence[str] = SHIPPED) -> list[str]:
    """The names among ``names`` that have a shipped folder with a ``config.json``."""
    return [n for n in names if (MODELS_DIR / n / "config.json").is_file()]


def evaluate_learned(
    models: Sequence[str],
    n_goals: int = 100,
    baselines: Sequence[str] = BASELINES,
    seed: int = TEST_SUITE_SEED,
    progress: bool = True,
    on_episode: Callable[[EpisodeRecord], None] | None = None,
    shielded: bool = True,
) -> EvaluationReport:
    """Run shipped models and registered baselines on ``ReachBoom-v0`` (moderate limits).

    The RL models (SB3) run as trained (``<name>``: no speed shield, so their own violations count) and,
    with ``shielded``, again behind :func:`policies.base.clip_speed_demand` (``<name>+shield``), the
    speed shield the distilled student runs behind.

    Args:
        models: shipped model names (folders in :data:`MODELS_DIR`).
        n_goals: goals in the held-out suite (reset seeds ``seed`` .. ``seed + n_goals - 1``).
        baselines: registered policy names run on the same suite.
        seed: first reset seed.
        progress: tqdm bar.
        on_episode: called with each finished episode record.
    """

    def factory(name: str, shield: bool | None = None) -> Callable[[Any], LearnedPolicy]:
        label = name + SHIELD_SUFFIX if shield else name
        return lambda env: LearnedPolicy.from_env(env, MODELS_DIR / name, name=label, speed_shield=shield)

    policies: dict[str, Any] = {b: b for b in baselines}
    policies.update({m: factory(m) for m in models})
    if shielded:  # the RL models again, behind the distilled student's speed shield
        policies.update(
            {m + SHIELD_SUFFIX: factory(m, True) for m in models if model_meta(m)["kind"] == "sb3"}
        )
    return evaluate(
        policies, "ReachBoom-v0", suite=random_suite(n_goals, seed), progress=progress, on_episode=on_episode
    )


def model_meta(name: str) -> dict[str, Any]:
    """A shipped model's ``config.json``."""
    meta: dict[str, Any] = json.loads((MODELS_DIR / name / "config.json").read_text())
    return meta


def _fmt_minutes(seconds: float | None) -> str:
    return "" if seconds is None else f"{seconds / 60:.1f}"


def training_table(models: Sequence[str]) -> str:
    """Markdown table of each model's training: algorithm, env steps, wall time, model size."""
    head = (
        "| model | trained with | env steps (teacher labels) | training wall time (min) | checkpoint | "
        "file size (kB) |\n|---|---|---|---|---|---|\n"
    )
    rows = []
    for m in models:
        meta = model_meta(m)
        files = [f for f in (MODELS_DIR / m).iterdir() if f.suffix in (".zip", ".pkl", ".pt")]
        size = sum(f.stat().st_size for f in files)
        if meta["kind"] == "sb3":
            how = f"{meta['algo'].upper().replace('_HER', ' + HER')} on `{meta['env_id']}`"
            steps = f"{meta['env_steps']:,}"
            ckpt = meta.get("checkpoint", "")
        else:
            how = "BC + DAgger from SCP-MPC"
            steps = f"{meta['env_steps']:,} ({meta['labels']:,} labels)"
            ckpt = f"after {meta['history'][-1]['stage']}"
        minutes = _fmt_minutes(meta.get("train_wall_time_s"))
        rows.append(f"| {m} | {how} | {steps} | {minutes} | {ckpt} | {size / 1024:.0f} |")
    return head + "\n".join(rows) + "\n"


#: Columns of :func:`seeds_table`.
SEED_COLUMNS: list[Column] = [
    ("model", "model"), ("seed", "seed"),
    ("validation success at the checkpoint", "validation_success_at_checkpoint", ".0%"),
    ("env steps", "env_steps", ","), ("wall time (min)", "wall_time_s", lambda v: f"{v / 60:.1f}"),
    ("shipped", "shipped"),
]  # fmt: skip


def seeds_table(models: Sequence[str]) -> str:
    """Markdown table of every training seed of each RL model (from its ``config.json`` ``seeds``)."""
    rows = [
        {**sd, "model": m, "shipped": "yes" if sd["seed"] == meta.get("seed") else ""}
        for m in models
        for meta in (model_meta(m),)
        for sd in meta.get("seeds", [])
    ]
    return "\n".join(markdown_table(rows, SEED_COLUMNS)) + "\n" if rows else ""


def _verdict(name: str, c: dict[str, Any], mpc: dict[str, Any]) -> tuple[list[str], list[str]]:
    """What ``name`` does better and worse than MPC, from :func:`comparisons` entry ``c``."""
    wins: list[str] = []
    losses: list[str] = []

    def side(better: bool, worse: bool, text: str) -> None:
        (wins if better else losses if worse else []).append(text)

    s, sm = c["success_rate"], mpc["success_rate"]
    side(s > sm, s < sm, f"success {s:.0%} vs {sm:.0%}")
    if s == sm:
        wins.append(f"matches its success ({s:.0%})")
    x = c["compute_speedup_vs_mpc_median"]
    side(x > 1, x < 1, f"compute per step {x:.0f}x {'less' if x > 1 else 'more'} than MPC (median)")
    if c["effort_ratio_to_mpc"] is not None:
        e = c["effort_ratio_to_mpc"]  # within 2 %: a tie, listed on neither side
        side(e < 0.98, e > 1.02, f"effort {e:.2f}x MPC's")
    t, tm = c["time_to_goal_s"], c["mpc_time_to_goal_s"]
    if np.isfinite(t) and np.isfinite(tm):  # compared at the 0.1 s the table prints
        side(round(t, 1) < round(tm, 1), round(t, 1) > round(tm, 1), f"time to goal {t:.1f} s vs {tm:.1f} s")
    v, vm = c["constraint_violation_steps"], mpc["constraint_violation_steps"]
    side(v < vm, v > vm, f"constraint-violation steps {v} vs {vm}")
    return wins, losses


def verdict_table(report: EvaluationReport, models: Sequence[str]) -> str:
    """Markdown: per policy, where it beats SCP-MPC and where it loses (all measured in this run)."""
    comp = comparisons(report)
    if not comp:
        return ""
    mpc = report.metrics["mpc"]
    rows = []
    for name, c in comp.items():
        base = name.removesuffix(SHIELD_SUFFIX)
        if base not in models:
            continue
        wins, losses = _verdict(name, c, mpc)
        meta = model_meta(base)
        minutes = (meta.get("train_wall_time_s") or 0.0) / 60
        seeds = meta.get("median_of", 1)
        how = "distillation from MPC" if meta["kind"] != "sb3" else f"{seeds} seed(s) of RL training"
        losses.append(f"needs training ({minutes:.0f} min per model; {how}) and retraining for other limits")
        rows.append({"policy": name, "wins": "; ".join(wins) or "-", "losses": "; ".join(losses)})
    columns: list[Column] = [("policy", "policy"), ("beats MPC on", "wins"), ("loses to MPC on", "losses")]
    return "\n".join(markdown_table(rows, columns)) + "\n"


def comparisons(report: EvaluationReport) -> dict[str, Any]:
    """Ratios the targets are stated in: each learned policy against MPC (effort, compute, success)."""
    m = report.metrics
    if "mpc" not in m:
        return {}
    ref = m["mpc"]
    out: dict[str, Any] = {}
    for name, v in m.items():
        if name == "mpc":
            continue
        out[name] = {
            "success_rate": v["success_rate"],
            "effort_ratio_to_mpc": v["effort_mean"] / ref["effort_mean"] if ref["effort_mean"] > 0 else None,
            "compute_speedup_vs_mpc_median": ref["compute_ms_median"] / v["compute_ms_median"],
            "time_to_goal_s": v["time_to_goal_mean"],
            "mpc_time_to_goal_s": ref["time_to_goal_mean"],
            "limit_violation_steps": v["limit_violation_steps"],
            "constraint_violation_steps": v["constraint_violation_steps"],
        }
    return out


def _read_curve(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = list(csv.DictReader(open(path)))
    return (
        np.array([float(r["env_steps"]) for r in rows]),
        np.array([float(r["success_rate"]) for r in rows]),
    )


#: Bootstrap resamples (over seeds) of the learning curves' 95 % confidence band.
N_BOOTSTRAP = 2000


def read_seed_curves(path: str | Path) -> dict[int, dict[str, np.ndarray]]:
    """A ``seeds.csv`` (``studies.training.write_seed_curves``): seed -> column name -> values (n,)."""
    out: dict[int, dict[str, list[float]]] = {}
    for r in csv.DictReader(open(path)):
        cols = out.setdefault(int(r["seed"]), {"env_steps": [], "wall_time_s": [], "success_rate": []})
        for k in cols:
            cols[k].append(float(r[k]))
    return {s: {k: np.asarray(v) for k, v in c.items()} for s, c in out.items()}


def aggregate_seeds(
    curves: dict[int, dict[str, np.ndarray]], x: str, n_points: int = 60, seed: int = 0
) -> dict[str, np.ndarray]:
    """Mean success across seeds and its 95 % bootstrap confidence interval on a common grid of ``x``.

    Each seed's curve (success rate vs ``x`` = ``env_steps`` or ``wall_time_s``) is interpolated
    linearly onto ``n_points`` values of ``x`` from 0 to the shortest seed's last evaluation (so every
    grid point has every seed; success is 0 at x = 0, before any learning). The interval takes the 2.5
    and 97.5 percentiles of the mean over :data:`N_BOOTSTRAP` resamples of the seeds with replacement.

    Returns:
        ``x`` (n_points,), ``mean``, ``lo``, ``hi`` (n_points,) in [0, 1], and ``per_seed`` (S, n_points).
    """
    if not curves:
        raise ValueError("curves must hold at least one seed")
    end = min(float(c[x][-1]) for c in curves.values())
    grid = np.linspace(0.0, end, n_points)
    per_seed = np.array(
        [np.interp(grid, np.r_[0.0, c[x]], np.r_[0.0, c["success_rate"]]) for c in curves.values()]
    )
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, per_seed.shape[0], size=(N_BOOTSTRAP, per_seed.shape[0]))
    means = per_seed[picks].mean(axis=1)  # (N_BOOTSTRAP, n_points)
    return {
        "x": grid,
        "mean": per_seed.mean(axis=0),
        "lo": np.percentile(means, 2.5, axis=0),
        "hi": np.percentile(means, 97.5, axis=0),
        "per_seed": per_seed,
    }


def seed_curve_rows(models: Sequence[str]) -> list[dict[str, Any]]:
    """Rows (model, x kind, x, mean, lo, hi, seeds) of every model's aggregated seed curves (those with
    a ``seeds.csv``), for both x kinds (``env_steps``, ``wall_time_s``)."""
    rows: list[dict[str, Any]] = []
    for m in models:
        path = MODELS_DIR / m / "seeds.csv"
        if not path.is_file():
            continue
        curves = read_seed_curves(path)
        for x in ("env_steps", "wall_time_s"):
            agg = aggregate_seeds(curves, x)
            for i in range(len(agg["x"])):
                rows.append(
                    {
                        "model": m,
                        "x_kind": x,
                        "x": float(agg["x"][i]),
                        "mean": float(agg["mean"][i]),
                        "ci95_lo": float(agg["lo"][i]),
                        "ci95_hi": float(agg["hi"][i]),
                        "seeds": len(curves),
                    }
                )
    return rows


def write_seed_curves_csv(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """The aggregated curves (rows of :func:`seed_curve_rows`) as CSV."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["model", "x_kind", "x", "mean", "ci95_lo", "ci95_hi", "seeds"])
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return out


def plot_seed_curves(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """PNG: validation success vs env steps and vs wall time, mean and 95 % bootstrap CI across seeds
    (rows of :func:`seed_curve_rows`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for m in dict.fromkeys(r["model"] for r in rows):
        for ax, x, scale in ((axes[0], "env_steps", 1.0), (axes[1], "wall_time_s", 1 / 60)):
            sel = [r for r in rows if r["model"] == m and r["x_kind"] == x]
            xs = np.array([r["x"] for r in sel]) * scale
            mean, lo, hi = (100 * np.array([r[k] for r in sel]) for k in ("mean", "ci95_lo", "ci95_hi"))
            (line,) = ax.plot(xs, mean, label=f"{m} (mean of {sel[0]['seeds']} seeds)")
            ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2)
    axes[0].set(xlabel="env steps (0.1 s each)", ylabel="success on validation suite (%)")
    axes[1].set(xlabel="training wall time (min; 2-3 runs shared the 2 cores)", ylabel="success (%)")
    for ax in axes:
        ax.axhline(90, color="grey", lw=0.8, ls="--")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    axes[0].set_title("RL learning curves: mean and 95 % bootstrap CI over seeds")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_curves(models: Sequence[str], path: str | Path) -> Path:
    """PNG: validation success vs env steps (RL) and vs teacher labels (distillation)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for m in models:
        meta = model_meta(m)
        if meta["kind"] == "sb3" and (MODELS_DIR / m / "curve.csv").is_file():
            steps, succ = _read_curve(MODELS_DIR / m / "curve.csv")
            label = f"{m} ({_fmt_minutes(meta['train_wall_time_s'])} min)"
            ax1.plot(steps, 100 * succ, marker=".", label=label)
        elif meta["kind"] == "torch" and meta.get("history"):
            h = meta["history"]
            ax2.plot(
                [r["teacher_steps"] for r in h], [100 * r["val_success"] for r in h], marker="o", label=m
            )
            for r in h:
                ax2.annotate(r["stage"], (r["teacher_steps"], 100 * r["val_success"]), fontsize=7)
    ax1.set(xlabel="env steps", ylabel="success on validation suite (%)", title="RL training curves")
    ax2.set(xlabel="MPC-labelled states", ylabel="success on validation suite (%)", title="Distillation")
    for ax in (ax1, ax2):
        ax.axhline(90, color="grey", lw=0.8, ls="--")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_paper_task(models: Sequence[str], path: str | Path, baselines: Sequence[str] = ("mpc",)) -> Path:
    """PNG: the paper's reach task (start [0, 0, 0.05] m, goal [0.5, 0.5, 1.5] m) under each policy.

    Left: distance to the goal over time; right: the three inputs normalized by their limits.
    """
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from policies.evaluation import paper_reach_suite, run_episode
    from policies.registry import make_policy

    env = gym.make("ReachBoom-v0")
    (episode,) = paper_reach_suite()
    u_max = env.unwrapped.config.u_max_array  # type: ignore[attr-defined]
    dt = env.unwrapped.config.dt  # type: ignore[attr-defined]
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6))
    runs: dict[str, Any] = {b: make_policy(b, env) for b in baselines}
    runs.update({m: LearnedPolicy.from_env(env, MODELS_DIR / m) for m in models})
    for name, pol in runs.items():
        rec = run_episode(env, pol, episode, name, keep_trajectory=True)
        assert rec.p_ee is not None and rec.applied is not None and rec.goal is not None
        t = np.arange(len(rec.p_ee)) * dt
        dist = np.linalg.norm(rec.p_ee - rec.goal, axis=1)
        ok = "reached" if rec.success else "not reached"
        axes[0].plot(t, dist, label=f"{name} ({ok})")
        for j in range(3):
            axes[j + 1].step(t[:-1], rec.applied[:, j] / u_max[j], where="post", label=name)
    env.close()
    axes[0].set(xlabel="t (s)", ylabel="|p_ee - p_goal| (m)", yscale="log", title="paper reach task")
    for j, lab in enumerate(("u1 / u1_max (theta1)", "u2 / u2_max (theta2)", "u3 / u3_max (d3)")):
        axes[j + 1].set(xlabel="t (s)", ylabel=lab, ylim=(-1.1, 1.1))
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def write_report(
    report: EvaluationReport,
    models: Sequence[str],
    md_path: str | Path,
    json_path: str | Path,
    figure_path: str | Path,
    n_goals: int,
    figure_link: str = "docs/figures/learned_curves.png",
) -> None:
    """Write the markdown results, the JSON (metrics, comparisons, per-episode records) and the curves.

    ``figure_link`` is the image path written into the markdown (relative to the repository root, where
    ``scripts/update_readme.py`` splices it into README.md).
    """
    comp = comparisons(report)
    plot_curves(models, figure_path)
    seeds_png = Path(figure_path).with_name("learned_seed_curves.png")
    seed_rows = seed_curve_rows(models)  # the bootstrap once, for the figure and its CSV
    plot_seed_curves(seed_rows, seeds_png)
    write_seed_curves_csv(seed_rows, Path(json_path).with_name("learned_seed_curves.csv"))
    paper_png = Path(figure_path).with_name("learned_paper_task.png")
    plot_paper_task(models, paper_png)
    report.write(json_path, None)
    data = json.loads(Path(json_path).read_text())
    data["comparisons"] = comp
    data["suite"] = {"env": "ReachBoom-v0", "first_seed": TEST_SUITE_SEED, "goals": n_goals}
    data["training"] = {m: {k: v for k, v in model_meta(m).items() if k != "hyperparams"} for m in models}
    data["machine"] = {"cpu_count": os.cpu_count(), "load_average": list(os.getloadavg())}
    Path(json_path).write_text(json.dumps(data, indent=2, default=str) + "\n")
    holds = ", ".join(
        f"{m} {model_meta(m).get('action_repeat', 1)}" for m in models if model_meta(m)["kind"] == "sb3"
    )
    lines = [
        "## Learned policies vs SCP-MPC",
        "",
        f"Generated by `scripts/learned_report.py`: {n_goals} held-out goals of `ReachBoom-v0` (moderate "
        f"limits; reset seeds {TEST_SUITE_SEED}..{TEST_SUITE_SEED + n_goals - 1}), run through "
        "`policies.evaluation.evaluate`. Effort is Σ uᵀRu of the applied actions; limit violations are "
        "steps whose requested action exceeded the actuator limit; constraint violations are steps with "
        "any limit, joint-range or joint-speed constraint above zero. Compute is the wall time of one "
        f"`predict` call on this {os.cpu_count()}-core machine, shared with other jobs while measured "
        f"(load average {os.getloadavg()[0]:.1f}). The RL models decide every `action_repeat` env steps "
        f"(their `config.json`: {holds}) and hold the action in between, so their median is a held step "
        "and their p99 a network forward pass; MPC and the distilled student compute every step. The "
        "speed-up column divides medians per env step.",
        "",
        report.to_markdown(),
        "### Against MPC",
        "",
        "| policy | success | effort / MPC's | compute speed-up vs MPC (median) | time to goal (s) vs MPC's "
        "| constraint-violation steps |",
        "|---|---|---|---|---|---|",
    ]
    for name, c in comp.items():
        eff = "" if c["effort_ratio_to_mpc"] is None else f"{c['effort_ratio_to_mpc']:.3f}"
        lines.append(
            f"| {name} | {c['success_rate']:.0%} | {eff} | {c['compute_speedup_vs_mpc_median']:.1f}× "
            f"| {c['time_to_goal_s']:.1f} vs {c['mpc_time_to_goal_s']:.1f} "
            f"| {c['constraint_violation_steps']} |"
        )
    lines += [
        "",
        "### Where the learned policies beat SCP-MPC and where they lose",
        "",
        "Measured in this run on the same goals (`+shield`: the RL model behind the speed shield "
        "`policies.base.clip_speed_demand`, the distilled student's; without it the RL models ask the "
        "saturating boom motor for more than its speed limit). Robustness (perturbed plants, noise, "
        "delay) is not measured here: see the robustness study (`scripts/robustness.py`), whose "
        "learned rows are only as recent as its last run.",
        "",
        verdict_table(report, models),
        "### Training",
        "",
        training_table(models),
        seeds_table(models),
        f"![learning curves over seeds]({Path(figure_link).with_name(seeds_png.name).as_posix()})",
        "",
        "Mean validation success over the seeds with a 95 % bootstrap interval (data: "
        "`learned_seed_curves.csv` beside this page's JSON); the shipped model is the median seed. "
        "Below: the shipped models' own curves and the distillation.",
        "",
        f"![learning curves]({figure_link})",
        "",
        f"![paper reach task]({Path(figure_link).with_name(paper_png.name).as_posix()})",
        "",
    ]
    Path(md_path).parent.mkdir(parents=True, exist_ok=True)
    Path(md_path).write_text("\n".join(lines))
