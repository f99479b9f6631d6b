"""Distil SCP-MPC into a small MLP: behaviour cloning on MPC rollouts, then DAgger.

The student is :class:`policies.student.DistilledMLP`: features [q_goal - q, qd, q] of the 15-float
observation, standardized with statistics of the behaviour-cloning data, two tanh hidden layers, and a
``tanh`` output scaled by the actuator limits, so |u_i| <= u_max_i holds by construction.

Pipeline (:func:`distill`), every random draw seeded from ``DistillConfig.seed``:

1. Behaviour cloning: the MPC (the teacher) runs ``bc_episodes`` episodes on seeded goals; every
   (observation, MPC action) pair is kept; the student is fit by mean-squared error on the actions
   normalized by u_max.
2. DAgger (Ross et al., 2011): for ``dagger_iterations`` rounds, roll out the mixture that applies the
   teacher's action with probability beta_i = ``beta0`` ** (i + 1) and the student's otherwise; the teacher
   labels every visited state (it re-plans from each measured state, as it would in closed loop); the
   pairs join the data set and the student is refit (warm-started).
3. After BC and after each round the student is scored on a fixed validation goal suite; the history
   (success, effort, labels) is returned and saved beside the model.

The teacher is any policy with the shared interface (``predict``/``reset``); by default
``MPCPolicy.from_env(env, estimator=False)``: the safe SCP-MPC's bare loop. The default MPC's estimator
assumes its own commands reached the plant, which is false on the DAgger rounds' student steps; the
student's own speed shield (``LearnedPolicy.speed_shield``) clips what it asks of the motors.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from policies.student import DistilledMLP, features

FloatArray = NDArray[np.float64]

#: Seed offsets of the goal suites (BC, each DAgger round, validation) so they never overlap.
_BC_SEED, _DAGGER_SEED, _VAL_SEED = 1_000_000, 2_000_000, 3_000_000


@dataclass(frozen=True)
class DistillConfig:
    """Distillation settings.

    Attributes:
        env_id: env the teacher and student run in.
        env_kwargs: its keyword arguments.
        hidden: student hidden widths.
        bc_episodes: teacher episodes for behaviour cloning.
        dagger_iterations: DAgger rounds after BC.
        dagger_episodes: episodes per round.
        beta0: teacher-mixing base; round i (0-based) applies the teacher with probability beta0^(i+1).
        bc_epochs: passes over the data for the BC fit.
        dagger_epochs: passes over the aggregated data per DAgger refit.
        batch_size: minibatch size.
        lr: Adam learning rate.
        val_episodes: validation goals scored after BC and after each round.
        seed: seed of everything (goals, mixing, initialization, minibatches).
        teacher_kwargs: keyword arguments of ``MPCPolicy.from_env`` (default ``{"estimator": False}``).
    """

    env_id: str = "ReachBoom-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    hidden: tuple[int, ...] = (64, 64)
    bc_episodes: int = 100
    dagger_iterations: int = 4
    dagger_episodes: int = 40
    beta0: float = 0.5
    bc_epochs: int = 300
    dagger_epochs: int = 100
    batch_size: int = 512
    lr: float = 1e-3
    val_episodes: int = 50
    seed: int = 0
    teacher_kwargs: dict[str, Any] = field(default_factory=lambda: {"estimator": False})

    def __post_init__(self) -> None:
        for name in ("bc_episodes", "bc_epochs", "batch_size", "val_episodes"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        for name in ("dagger_iterations", "dagger_episodes", "dagger_epochs"):
            v = getattr(self, name)
            if int(v) != v or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        if not 0.0 <= self.beta0 <= 1.0:
            raise ValueError(f"beta0 must be in [0, 1], got {self.beta0!r}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr!r}")
        if not self.hidden or any(int(h) != h or h < 1 for h in self.hidden):
            raise ValueError(f"hidden must be widths >= 1, got {self.hidden!r}")


@dataclass
class DistillResult:
    """What :func:`distill` produced.

    Attributes:
        student: the trained :class:`DistilledMLP` (torch module, eval mode).
        history: one dict per stage (``bc``, ``dagger_1``, ...): labels so far, validation success rate,
            mean effort sum u^T R u, mean final distance (m), fit loss, teacher steps, wall time (s).
        n_labels: (observation, action) pairs in the final data set.
        teacher_steps: teacher queries made (each one an MPC step).
        wall_time: total time, s.
    """

    student: DistilledMLP
    history: list[dict[str, Any]]
    n_labels: int
    teacher_steps: int
    wall_time: float


Actor = Callable[[FloatArray], FloatArray]


def _rollout(
    env: Any,
    seed: int,
    teacher: Any | None,
    student: Actor | None,
    beta: float,
    rng: np.random.Generator,
) -> tuple[list[FloatArray], list[FloatArray], dict[str, float]]:
    """One episode. Returns visited observations, teacher labels (empty if no teacher), and stats.

    The action applied is the teacher's with probability ``beta`` (per step), else the student's.
    """
    obs, _ = env.reset(seed=seed)
    if teacher is not None:
        teacher.reset()
    r_diag = np.asarray(env.unwrapped.config.R)
    visited, labels = [], []
    effort, success, distance, steps = 0.0, False, float("nan"), 0
    done = False
    while not done:
        o = np.asarray(obs, dtype=float)
        a_teacher = None
        if teacher is not None:
            a_teacher, _ = teacher.predict(o)
            visited.append(o)
            labels.append(np.asarray(a_teacher, dtype=float))
        use_teacher = student is None or (a_teacher is not None and rng.random() < beta)
        a = a_teacher if use_teacher or student is None else student(o[None])[0]
        obs, _, terminated, truncated, info = env.step(np.asarray(a, dtype=float))
        u = np.asarray(info["applied_action"], dtype=float)
        effort += float(u @ (r_diag * u))
        success, distance, steps = bool(info["is_success"]), float(info["distance"]), steps + 1
        done = terminated or truncated
    return (
        visited,
        labels,
        {"success": float(success), "effort": effort, "distance": distance, "steps": steps},
    )


def _fit(
    student: DistilledMLP,
    obs: FloatArray,
    actions: FloatArray,
    epochs: int,
    cfg: DistillConfig,
    rng: np.random.Generator,
) -> float:
    """Minimize the MSE of normalized actions over ``epochs`` passes; returns the last epoch's loss."""
    student.train()
    opt = torch.optim.Adam(student.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(epochs, 1), eta_min=cfg.lr * 0.05)
    x = torch.as_tensor(obs, dtype=torch.float64)
    y = torch.as_tensor(actions / student.u_max.numpy(), dtype=torch.float64)
    n = x.shape[0]
    loss_value = float("nan")
    for _ in range(epochs):
        perm = torch.as_tensor(rng.permutation(n))
        total = 0.0
        for i in range(0, n, cfg.batch_size):
            idx = perm[i : i + cfg.batch_size]
            loss = torch.mean((student.normalized(x[idx]) - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        sched.step()
        loss_value = total / n
    student.eval()
    student.refresh_numpy()
    return loss_value


def _validate(
    env: Any, student: DistilledMLP, cfg: DistillConfig, rng: np.random.Generator
) -> dict[str, float]:
    stats = [
        _rollout(env, cfg.seed + _VAL_SEED + k, None, student.numpy_forward, 0.0, rng)[2]
        for k in range(cfg.val_episodes)
    ]
    return {
        "val_success": float(np.mean([s["success"] for s in stats])),
        "val_effort": float(np.mean([s["effort"] for s in stats])),
        "val_final_distance": float(np.mean([s["distance"] for s in stats])),
    }


def distill(
    cfg: DistillConfig,
    teacher: Any | None = None,
    progress: bool = True,
    log: Callable[[dict[str, Any]], None] | None = None,
) -> DistillResult:
    """Run BC then DAgger (see the module docstring) and return the trained student.

    Args:
        cfg: settings.
        teacher: labelling policy (``predict``/``reset``); default ``MPCPolicy.from_env(env,
            **cfg.teacher_kwargs)``.
        progress: show tqdm progress bars.
        log: called with each stage's history row as soon as it is done (e.g. to write it to disk).
    """
    import gymnasium as gym
    from tqdm.auto import tqdm

    import reachboom_gym  # noqa: F401  (registers the env ids)

    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    t0 = time.perf_counter()
    env = gym.make(cfg.env_id, **cfg.env_kwargs)
    if teacher is None:
        from policies.mpc import MPCPolicy

        teacher = MPCPolicy.from_env(env, **cfg.teacher_kwargs)
    u_max = np.asarray(env.unwrapped.config.u_max, dtype=np.float64)  # type: ignore[attr-defined]
    obs_data: list[FloatArray] = []
    act_data: list[FloatArray] = []
    history: list[dict[str, Any]] = []
    teacher_steps = 0

    def record(stage: str, loss: float) -> None:
        row = {
            "stage": stage,
            "labels": len(obs_data),
            "teacher_steps": teacher_steps,
            "fit_loss": loss,
            **_validate(env, student, cfg, rng),
            "wall_time_s": time.perf_counter() - t0,
        }
        history.append(row)
        if log is not None:
            log(row)

    for k in tqdm(range(cfg.bc_episodes), desc="BC: MPC rollouts", disable=not progress):
        v, lab, _ = _rollout(env, cfg.seed + _BC_SEED + k, teacher, None, 1.0, rng)
        obs_data += v
        act_data += lab
        teacher_steps += len(v)
    x_bc = np.asarray(obs_data)
    f_bc = features(x_bc)
    student = DistilledMLP(u_max, cfg.hidden, f_bc.mean(axis=0), f_bc.std(axis=0) + 1e-6)
    loss = _fit(student, x_bc, np.asarray(act_data), cfg.bc_epochs, cfg, rng)
    record("bc", loss)
    for i in tqdm(range(cfg.dagger_iterations), desc="DAgger", disable=not progress):
        beta = cfg.beta0 ** (i + 1)
        for k in range(cfg.dagger_episodes):
            seed = cfg.seed + _DAGGER_SEED + 10_000 * i + k
            v, lab, _ = _rollout(env, seed, teacher, student.numpy_forward, beta, rng)
            obs_data += v
            act_data += lab
            teacher_steps += len(v)
        loss = _fit(student, np.asarray(obs_data), np.asarray(act_data), cfg.dagger_epochs, cfg, rng)
        record(f"dagger_{i + 1}", loss)
    env.close()
    return DistillResult(student, history, len(obs_data), teacher_steps, time.perf_counter() - t0)


def config_dict(cfg: DistillConfig) -> dict[str, Any]:
    """The config as plain JSON-able data."""
    d = asdict(cfg)
    d["hidden"] = list(cfg.hidden)
    return d
