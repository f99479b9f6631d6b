"""RL training against the ReachBoom envs: a thin layer over RL Zoo's ``ExperimentManager``.

RL Zoo (``rl_zoo3``) reads the hyperparameter YAML, builds the vectorized env with its wrappers
(``RescaleAction``), ``VecNormalize``, the TensorBoard logger, checkpoints and the progress bar. This
module changes two things only:

- the evaluation callback runs on a *fixed* seeded goal suite: the eval env is re-seeded before every
  evaluation, so each point of the learning curve scores the same goals (SB3's ``EvalCallback`` reads
  ``info["is_success"]`` at each episode's end);
- a wall-clock budget (``max_minutes``) stops training, and every evaluation appends a row (env steps,
  wall time, success rate) to ``curve.csv`` while training runs; ``train_summary.json`` records the
  total wall time and environment steps at the end.

Algorithms: ``ppo`` and ``sac`` on ``ReachBoom-v0``; ``sac_her`` is SAC with SB3's
``HerReplayBuffer`` on ``ReachBoomGoal-v0`` (its YAML entry sits in ``studies/hyperparams/sac.yml``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CheckpointCallback,
    EvalCallback,
    ProgressBarCallback,
)

from policies.learned import DEFAULT_ACTION_REPEAT, action_repeat_of, observation_map_of
from studies.hyperparams import HYPERPARAMS_DIR

#: Algorithm name -> (rl_zoo3 algorithm, env id, YAML file in ``studies/hyperparams/``).
ALGORITHMS: dict[str, tuple[str, str, str]] = {
    "ppo": ("ppo", "ReachBoom-v0", "ppo.yml"),
    "sac": ("sac", "ReachBoom-v0", "sac.yml"),
    "sac_her": ("sac", "ReachBoomGoal-v0", "sac.yml"),
}

#: Seed of the fixed validation goal suite used during training (the held-out test suite differs).
EVAL_SUITE_SEED = 10_000

#: File (in the run folder) of the VecNormalize statistics saved with ``best_model.zip``.
BEST_VECNORMALIZE = "best_vecnormalize.pkl"


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        algo: ``ppo``, ``sac`` or ``sac_her`` (see :data:`ALGORITHMS`).
        seed: RNG seed of the algorithm and the training envs.
        timesteps: agent-step budget (decisions: env steps / ``ActionRepeat.repeat``); ``None`` takes
            ``n_timesteps`` from the YAML.
        max_minutes: wall-clock budget, min (``None``: none); training stops at the first of the two.
        log_folder: RL Zoo log folder (run in ``<log_folder>/<algo>/<env>_<n>``).
        tensorboard: TensorBoard log folder (``""`` disables it).
        eval_freq: agent steps (decisions) between evaluations (summed over the parallel envs).
        eval_episodes: goals in the fixed validation suite.
        eval_seed: seed of the validation suite.
        save_freq: env steps between checkpoints (``-1``: none).
        hyperparams: YAML file (``None``: ``studies/hyperparams/<algo>.yml``, shipped with the package).
        overrides: hyperparameters that replace the YAML's (e.g. ``{"learning_starts": 100}``).
        env_kwargs: env keyword arguments that replace the YAML's ``env_kwargs``.
        progress: show SB3's progress bar.
        verbose: SB3 verbosity.
        num_threads: torch CPU threads (1 is fastest for these small networks).
        checkpoint_minutes: wall-clock marks (min) at which the model and its statistics are saved
            (``wallclock_<m>min.zip``), e.g. ``(30,)`` to keep the 30-minute model of a longer run.
    """

    algo: str = "sac"
    seed: int = 0
    timesteps: int | None = None
    max_minutes: float | None = None
    log_folder: str = "runs"
    tensorboard: str = "runs/tb"
    eval_freq: int = 4_000
    eval_episodes: int = 50
    eval_seed: int = EVAL_SUITE_SEED
    save_freq: int = 50_000
    hyperparams: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] | None = None
    progress: bool = True
    verbose: int = 0
    num_threads: int = 1
    checkpoint_minutes: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.algo not in ALGORITHMS:
            raise ValueError(f"unknown algo {self.algo!r}; accepted: {sorted(ALGORITHMS)}")
        if self.timesteps is not None and self.timesteps < 1:
            raise ValueError(f"timesteps must be >= 1, got {self.timesteps!r}")
        if self.max_minutes is not None and not self.max_minutes > 0:
            raise ValueError(f"max_minutes must be > 0, got {self.max_minutes!r}")
        if self.eval_freq < 1 or self.eval_episodes < 1:
            raise ValueError(
                f"eval_freq and eval_episodes must be >= 1, got {self.eval_freq!r}, {self.eval_episodes!r}"
            )


@dataclass
class TrainResult:
    """What a training run produced.

    Attributes:
        run_dir: the RL Zoo run folder (model ``<env>.zip``, ``best_model.zip``, ``curve.csv``, ...).
        model_path: the final model (.zip).
        vecnormalize_path: its ``VecNormalize`` statistics, or ``None`` when not normalized.
        env_steps: environment steps taken in training.
        wall_time: training wall time, s (model construction excluded, evaluations included).
        stopped_by: ``"timesteps"``, ``"wall_time"`` or ``"interrupted"``.
        final_success: success rate of the last evaluation on the validation suite (``nan`` if none).
        decisions: agent steps (SB3's ``num_timesteps``); ``env_steps / action_repeat`` up to the holds
            cut short by episode ends.
    """

    run_dir: str
    model_path: str
    vecnormalize_path: str | None
    env_steps: int
    wall_time: float
    stopped_by: str
    final_success: float
    decisions: int = 0


class JointStateGoalObservation(gym.ObservationWrapper):
    """For HER: ``observation`` keeps the joint state [q, qd] (6,) and drops the goal entries.

    ``ReachBoomGoal-v0``'s ``observation`` is the full 15-float vector, goal included. HER relabels
    ``desired_goal`` only, so a relabeled transition would still show the original goal inside
    ``observation``; keeping the joint state alone makes ``desired_goal`` the only goal the agent sees.
    ``achieved_goal`` and ``desired_goal`` pass through unchanged, and so does ``compute_reward``.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        space = env.observation_space
        assert isinstance(space, gym.spaces.Dict), "JointStateGoalObservation needs a Dict observation"
        full = space["observation"]
        assert isinstance(full, gym.spaces.Box)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(full.low[:6], full.high[:6], dtype=np.float32),
                "achieved_goal": space["achieved_goal"],
                "desired_goal": space["desired_goal"],
            }
        )

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        return {**observation, "observation": observation["observation"][:6]}


#: :class:`ActionRepeat`'s default period, env steps per decision (``LearnedPolicy`` reads a run's
#: wrapper list with the same default).
DEFAULT_REPEAT = DEFAULT_ACTION_REPEAT


def env_steps_taken(venv: Any) -> int:
    """Env steps (of 0.1 s) taken so far by a vec env's Monitor-wrapped envs (each decision counts its
    held steps), or -1 when the envs have no ``Monitor``."""
    try:
        return int(sum(venv.env_method("get_total_steps")))
    except AttributeError:
        return -1


class ActionRepeat(gym.Wrapper):
    """Each agent action is held for ``repeat`` env steps (a decision period of ``repeat * dt`` s).

    A reach of the moderate limits is 60-100 env steps of 0.1 s; at ``repeat=5`` it is 12-20 decisions,
    which shortens the credit assignment that SAC and PPO need for accelerate-then-brake. The hold ends
    early when the episode does (success, or the time limit), so the wrapped episode ends at the same env
    step as the unwrapped one. Reward of a decision: the sum of its env-step rewards; on a goal env
    (``compute_reward``, for HER) the reward of its last env step, so that relabeled rewards
    ``compute_reward(achieved, desired)`` match the stored ones. ``info`` is the last env step's.

    :class:`policies.learned.LearnedPolicy` replays the same hold (its ``action_repeat``, recorded in a
    shipped model's ``config.json``), so evaluation runs on the unwrapped registered env.
    """

    def __init__(self, env: gym.Env, repeat: int = DEFAULT_REPEAT) -> None:
        if int(repeat) != repeat or repeat < 1:
            raise ValueError(f"repeat must be an integer >= 1, got {repeat!r}")
        super().__init__(env)
        self.repeat = int(repeat)
        self.goal_env = isinstance(env.observation_space, gym.spaces.Dict)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        total = 0.0
        for _ in range(self.repeat):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total = float(reward) if self.goal_env else total + float(reward)
            if terminated or truncated:
                break
        return obs, total, terminated, truncated, info


class GoalErrorObservation(gym.ObservationWrapper):
    """Appends the goal errors to the 15-float observation: (21,) = [obs, q_goal - q, p_goal - p_ee].

    The errors are what a reach controller acts on; given them directly, the network need not learn
    to subtract two inputs of ~0.7 m spread to cm precision. :func:`goal_error_observation` is the same
    map for :class:`policies.learned.LearnedPolicy` (a shipped model's ``config.json`` records it as
    ``observation: goal_error``).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box) and space.shape == (15,), "needs the (15,) observation"
        span_q = space.high[6:9] - space.low[0:3]
        span_p = space.high[9:12] - space.low[12:15]
        self.observation_space = gym.spaces.Box(
            np.r_[space.low, -span_q, -span_p].astype(np.float32),
            np.r_[space.high, span_q, span_p].astype(np.float32),
            dtype=np.float32,
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        from policies.learned import goal_error_observation

        return goal_error_observation(observation[None, :])[0]


class SuiteEvalCallback(EvalCallback):
    """``EvalCallback`` on a fixed goal suite; appends each evaluation to ``curve.csv``."""

    def __init__(self, *args: Any, suite_seed: int, curve_path: str, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.suite_seed = suite_seed
        self.curve_path = curve_path
        self.t_start = time.perf_counter()
        self.last_success = float("nan")

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self.t_start = time.perf_counter()

    def _on_step(self) -> bool:
        due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if due:
            self.eval_env.seed(self.suite_seed)  # the next reset draws the same goals every time
        keep_going = bool(super()._on_step())
        if due:
            self.last_success = float(np.mean(self._is_success_buffer)) if self._is_success_buffer else 0.0
            self._append_row()
        return keep_going

    def _append_row(self) -> None:
        new = not os.path.exists(self.curve_path)
        with open(self.curve_path, "a", newline="") as f:
            w = csv.writer(f)
            if new:
                w.writerow(
                    ["env_steps", "wall_time_s", "success_rate", "mean_reward", "mean_ep_length", "decisions"]
                )
            steps = env_steps_taken(self.training_env)
            w.writerow(
                [
                    steps if steps >= 0 else self.num_timesteps,
                    f"{time.perf_counter() - self.t_start:.2f}",
                    f"{self.last_success:.4f}",
                    f"{self.last_mean_reward:.4f}",
                    f"{np.mean(self.evaluations_length[-1]):.2f}",
                    self.num_timesteps,
                ]
            )


class SaveBestVecNormalize(BaseCallback):
    """On a new best evaluation, saves the ``VecNormalize`` statistics beside ``best_model.zip``."""

    def __init__(self, path: str) -> None:
        super().__init__()
        self.path = path

    def _on_step(self) -> bool:
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            vec_normalize.save(self.path)
        return True


class WallClockLimit(BaseCallback):
    """Stops training once ``max_seconds`` of wall time have passed."""

    def __init__(self, max_seconds: float) -> None:
        super().__init__()
        self.max_seconds = max_seconds
        self.t_start = time.perf_counter()
        self.hit = False

    def _on_training_start(self) -> None:
        self.t_start = time.perf_counter()

    def _on_step(self) -> bool:
        self.hit = time.perf_counter() - self.t_start > self.max_seconds
        return not self.hit


class WallClockCheckpoints(BaseCallback):
    """Saves the model and its ``VecNormalize`` statistics when each wall-clock mark is passed."""

    def __init__(self, minutes: tuple[float, ...], save_path: str) -> None:
        super().__init__()
        self.pending = sorted(minutes)
        self.save_path = save_path
        self.t_start = time.perf_counter()
        self.saved: list[dict[str, Any]] = []

    def _on_training_start(self) -> None:
        self.t_start = time.perf_counter()

    def _on_step(self) -> bool:
        elapsed = time.perf_counter() - self.t_start
        while self.pending and elapsed >= 60.0 * self.pending[0]:
            m = self.pending.pop(0)
            stem = os.path.join(self.save_path, f"wallclock_{m:g}min")
            self.model.save(stem + ".zip")
            vec_normalize = self.model.get_vec_normalize_env()
            if vec_normalize is not None:
                vec_normalize.save(stem + "_vecnormalize.pkl")
            self.saved.append({"minutes": m, "env_steps": int(self.num_timesteps), "path": stem + ".zip"})
        return True


class ReachBoomExperimentManager(ExperimentManager):
    """RL Zoo's manager with the fixed-suite evaluation callback."""

    suite_seed: int = EVAL_SUITE_SEED

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
        out = super()._preprocess_hyperparams(hyperparams)
        if self._eval_env_kwargs_args is None:
            # RL Zoo gives the eval env the YAML's env_kwargs only when they came from the command line;
            # evaluate in the env the agent trains in (e.g. reward="dense").
            self.eval_env_kwargs = dict(self.env_kwargs)
        return out

    def create_callbacks(self) -> None:
        if self.show_progress:
            self.callbacks.append(ProgressBarCallback())
        if self.save_freq > 0:
            self.save_freq = max(self.save_freq // self.n_envs, 1)
            self.callbacks.append(
                CheckpointCallback(save_freq=self.save_freq, save_path=self.save_path, name_prefix="rl_model")
            )
        self.eval_freq = max(self.eval_freq // self.n_envs, 1)
        self.callbacks.append(
            SuiteEvalCallback(
                self.create_envs(self.n_eval_envs, eval_env=True),
                callback_on_new_best=SaveBestVecNormalize(os.path.join(self.save_path, BEST_VECNORMALIZE)),
                best_model_save_path=self.save_path,
                n_eval_episodes=self.n_eval_episodes,
                log_path=self.save_path,
                eval_freq=self.eval_freq,
                deterministic=True,
                suite_seed=self.suite_seed,
                curve_path=os.path.join(self.save_path, "curve.csv"),
            )
        )


def _zoo_args(cfg: TrainConfig, env_id: str, conf: str) -> argparse.Namespace:
    """The namespace RL Zoo saves as ``args.yml`` (what ``rl_zoo3.train`` would have parsed)."""
    return argparse.Namespace(
        algo=ALGORITHMS[cfg.algo][0],
        env=env_id,
        seed=cfg.seed,
        n_timesteps=cfg.timesteps or -1,
        conf_file=conf,
        log_folder=cfg.log_folder,
        tensorboard_log=cfg.tensorboard,
        eval_freq=cfg.eval_freq,
        eval_episodes=cfg.eval_episodes,
        save_freq=cfg.save_freq,
        gym_packages=["reachboom_gym"],
        env_kwargs=cfg.env_kwargs,
        hyperparams=cfg.overrides,
        max_minutes=cfg.max_minutes,
    )


def _stop_reason(wall_clock_hit: bool, steps: int, budget: int | None) -> str:
    """Why training ended: ``wall_time``, ``timesteps`` or ``interrupted`` (Ctrl-C; RL Zoo saves then)."""
    if wall_clock_hit:
        return "wall_time"
    return "timesteps" if budget is None or steps >= budget else "interrupted"


def train(cfg: TrainConfig) -> TrainResult:
    """Train one agent as configured; write the run folder; return where everything went.

    The run folder holds RL Zoo's files (``<env>.zip``, ``best_model.zip``, checkpoints,
    ``<env>/vecnormalize.pkl``, ``<env>/config.yml``, ``evaluations.npz``, Monitor CSVs) plus
    ``curve.csv`` (one row per evaluation) and ``train_summary.json`` (this result and the config).
    """
    import torch

    import reachboom_gym  # noqa: F401  (registers the env ids)

    torch.set_num_threads(cfg.num_threads)

    zoo_algo, env_id, yml = ALGORITHMS[cfg.algo]
    conf = cfg.hyperparams or str(HYPERPARAMS_DIR / yml)
    manager = ReachBoomExperimentManager(
        _zoo_args(cfg, env_id, conf),
        zoo_algo,
        env_id,
        cfg.log_folder,
        tensorboard_log=cfg.tensorboard,
        n_timesteps=cfg.timesteps or 0,
        eval_freq=cfg.eval_freq,
        n_eval_episodes=cfg.eval_episodes,
        save_freq=cfg.save_freq,
        hyperparams=dict(cfg.overrides),
        env_kwargs=cfg.env_kwargs,
        seed=cfg.seed,
        verbose=cfg.verbose,
        config=conf,
        show_progress=cfg.progress,
        log_interval=-1,
        device="cpu",
    )
    manager.suite_seed = cfg.eval_seed
    setup = manager.setup_experiment()
    assert setup is not None  # no hyperparameter optimization here
    model, _ = setup
    limit = WallClockLimit(cfg.max_minutes * 60.0) if cfg.max_minutes else None
    if limit is not None:
        manager.callbacks.append(limit)
    marks = WallClockCheckpoints(tuple(cfg.checkpoint_minutes), manager.save_path)
    manager.callbacks.append(marks)
    t0 = time.perf_counter()
    manager.learn(model)
    wall = time.perf_counter() - t0
    manager.save_trained_model(model)
    evals = [c for c in manager.callbacks if hasattr(c, "last_success")]
    env_steps = env_steps_taken(model.get_env())
    vecnorm = os.path.join(manager.params_path, "vecnormalize.pkl")
    result = TrainResult(
        run_dir=manager.save_path,
        model_path=os.path.join(manager.save_path, f"{env_id}.zip"),
        vecnormalize_path=vecnorm if manager.normalize else None,
        env_steps=env_steps if env_steps >= 0 else int(model.num_timesteps),
        wall_time=wall,
        stopped_by=_stop_reason(bool(limit and limit.hit), int(model.num_timesteps), manager.n_timesteps),
        final_success=evals[0].last_success if evals else float("nan"),
        decisions=int(model.num_timesteps),
    )
    summary = {
        "result": asdict(result),
        "config": asdict(cfg),
        "env_id": env_id,
        "wall_clock_checkpoints": marks.saved,
        "cpu_count": os.cpu_count(),
        "load_average_at_end": list(os.getloadavg()),
    }
    with open(os.path.join(manager.save_path, "train_summary.json"), "w") as f:
        json.dump(summary, f, indent=2, default=str)
    return result


def _zoo_config_loader() -> type:
    import yaml

    class Loader(yaml.SafeLoader):
        """Safe YAML loader that also reads RL Zoo's ``config.yml`` (an OrderedDict of pairs)."""

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        (pairs,) = loader.construct_sequence(node, deep=True)
        return dict(pairs)

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    return Loader


_ZooConfigLoader = _zoo_config_loader()


def export_model(run_dir: str | Path, out_dir: str | Path, name: str, which: str = "best") -> Path:
    """Copy a run's model into a shipped-model folder that :class:`policies.learned.LearnedPolicy` loads.

    Writes ``model.zip``, ``vecnormalize.pkl`` (the statistics saved with that model), ``curve.csv`` and
    ``config.json`` (name, algorithm, env, hyperparameters, training wall time and env steps, which
    checkpoint was taken).

    Args:
        run_dir: an RL Zoo run folder written by :func:`train`.
        out_dir: destination folder (created).
        name: the model's name in tables.
        which: ``best`` (best mean reward on the validation suite), ``final``, or a wall-clock checkpoint
            such as ``wallclock_30min``.
    """
    import shutil

    import yaml

    run = Path(run_dir)
    out = Path(out_dir)
    summary = json.loads((run / "train_summary.json").read_text())
    env_id = summary["env_id"]
    rows = list(csv.DictReader(open(run / "curve.csv"))) if (run / "curve.csv").is_file() else []
    env_steps, wall = summary["result"]["env_steps"], summary["result"]["wall_time"]
    val_success = float(rows[-1]["success_rate"]) if rows else None
    if which == "best":
        model_src, vn_src = run / "best_model.zip", run / BEST_VECNORMALIZE
        best = max(rows, key=lambda r: float(r["mean_reward"])) if rows else None
        note = "best mean reward on the validation suite"
        note += f", at {best['env_steps']} env steps" if best else ""
        val_success = float(best["success_rate"]) if best else None
    elif which == "final":
        model_src, vn_src, note = run / f"{env_id}.zip", run / env_id / "vecnormalize.pkl", "final model"
    elif which.startswith("wallclock_"):
        model_src, vn_src = run / f"{which}.zip", run / f"{which}_vecnormalize.pkl"
        marks = summary.get("wall_clock_checkpoints", [])
        mark = next((c for c in marks if Path(c["path"]).stem == which), None)
        if mark is None:
            raise ValueError(f"run {run} has no wall-clock checkpoint {which!r}")
        env_steps, wall = mark["env_steps"], 60.0 * mark["minutes"]
        note = f"model at {mark['minutes']:g} min of wall time ({env_steps} env steps)"
        before = [r for r in rows if float(r["wall_time_s"]) <= wall]
        val_success = float(before[-1]["success_rate"]) if before else None
    else:
        raise ValueError(f"which must be 'best', 'final' or 'wallclock_<m>min', got {which!r}")
    if not model_src.is_file():
        raise ValueError(f"no model {model_src} in run folder {run}")
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model_src, out / "model.zip")
    has_vn = vn_src.is_file()
    if has_vn:
        shutil.copyfile(vn_src, out / "vecnormalize.pkl")
    if rows:
        kept = rows
        if which.startswith("wallclock_"):
            kept = [r for r in rows if float(r["wall_time_s"]) <= wall + 1.0]
        with open(out / "curve.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(kept)
    with open(run / env_id / "config.yml") as f:
        hyper = yaml.load(f, Loader=_ZooConfigLoader)  # noqa: S506 - a safe loader plus one tag
    meta = {
        "name": name,
        "kind": "sb3",
        "algo": summary["config"]["algo"],
        "env_id": env_id,
        "model": "model.zip",
        "vecnormalize": "vecnormalize.pkl" if has_vn else None,
        "action_repeat": action_repeat_of(hyper),
        "observation": observation_map_of(hyper),
        "checkpoint": note,
        "validation_success_at_checkpoint": val_success,
        "env_steps": env_steps,
        "train_wall_time_s": wall,
        "run_env_steps": summary["result"]["env_steps"],
        "run_wall_time_s": summary["result"]["wall_time"],
        "stopped_by": _stop_reason(
            summary["result"]["stopped_by"] == "wall_time",
            summary["result"]["env_steps"],
            summary["config"]["timesteps"],
        ),
        "seed": summary["config"]["seed"],
        "hyperparams": hyper,
        "cpu_count": summary["cpu_count"],
        "load_average_at_end": summary["load_average_at_end"],
    }
    (out / "config.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
    return out


def _checkpoint_success(run: Path, which: str) -> float:
    """Validation success of a run's ``best`` (best mean reward) or ``final`` checkpoint."""
    rows = list(csv.DictReader(open(run / "curve.csv"))) if (run / "curve.csv").is_file() else []
    if not rows:
        return float("nan")
    row = max(rows, key=lambda r: float(r["mean_reward"])) if which == "best" else rows[-1]
    return float(row["success_rate"])


def median_run(run_dirs: list[str | Path], which: str = "best") -> Path:
    """The run whose checkpoint ``which`` has the median validation success (lower seed on ties).

    Args:
        run_dirs: an odd or even number (>= 1) of run folders written by :func:`train` (seeds of one
            algorithm); for an even number the lower of the two middle runs is taken.
        which: ``best`` or ``final`` (see :func:`export_model`).
    """
    if not run_dirs:
        raise ValueError("run_dirs must name at least one run folder")
    runs = [Path(r) for r in run_dirs]
    for r in runs:
        if not (r / "train_summary.json").is_file():
            raise ValueError(f"{r} is no training run (it has no train_summary.json)")
    seeds = [json.loads((r / "train_summary.json").read_text())["config"]["seed"] for r in runs]
    order = sorted(range(len(runs)), key=lambda i: (_checkpoint_success(runs[i], which), seeds[i]))
    return runs[order[(len(runs) - 1) // 2]]


def write_seed_curves(run_dirs: list[str | Path], path: str | Path) -> Path:
    """All seeds' validation curves in one CSV: seed, env_steps, decisions, wall_time_s, success_rate."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["seed", "env_steps", "decisions", "wall_time_s", "success_rate"])
        for r in map(Path, run_dirs):
            seed = json.loads((r / "train_summary.json").read_text())["config"]["seed"]
            for row in csv.DictReader(open(r / "curve.csv")):
                w.writerow(
                    [
                        seed,
                        row["env_steps"],
                        row.get("decisions", row["env_steps"]),
                        row["wall_time_s"],
                        row["success_rate"],
                    ]
                )
    return out


def export_median(run_dirs: list[str | Path], out_dir: str | Path, name: str, which: str = "best") -> Path:
    """Export the median seed of ``run_dirs`` (:func:`median_run`) with every seed's curve and summary.

    Writes what :func:`export_model` writes plus ``seeds.csv`` (:func:`write_seed_curves`) and, in
    ``config.json``, ``seeds``: per seed its run folder, validation success at the checkpoint, env steps
    and wall time, and ``median_of`` (how many seeds).
    """
    median = median_run(run_dirs, which)
    out = export_model(median, out_dir, name, which)
    write_seed_curves(run_dirs, out / "seeds.csv")
    meta = json.loads((out / "config.json").read_text())
    seeds = []
    for r in map(Path, run_dirs):
        summary = json.loads((r / "train_summary.json").read_text())
        seeds.append(
            {
                "seed": summary["config"]["seed"],
                "run_dir": str(r),
                "validation_success_at_checkpoint": _checkpoint_success(r, which),
                "env_steps": summary["result"]["env_steps"],
                "wall_time_s": summary["result"]["wall_time"],
            }
        )
    meta["seeds"] = seeds
    meta["median_of"] = len(seeds)
    (out / "config.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
    return out
