"""scripts/train.py (and rl_zoo3's own CLI) train PPO, SAC and SAC + HER for a few hundred steps."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import reachboom_gym  # noqa: F401
from policies.learned import LearnedPolicy

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "train.py"


def _train(tmp_path: Path, algo: str, extra: list[str]) -> dict[str, object]:
    sys.path.insert(0, str(ROOT / "scripts"))
    import train as train_script  # scripts/train.py

    argv = ["--algo", algo, "--seed", "1", "--log-folder", str(tmp_path)]
    argv += ["--tensorboard", str(tmp_path / "tb")]
    argv += ["--eval-freq", "200", "--eval-episodes", "2", "--save-freq", "200", "--no-progress", *extra]
    assert train_script.main(argv) == 0
    (summary,) = list(tmp_path.glob("*/*/train_summary.json"))
    return json.loads(summary.read_text())  # type: ignore[no-any-return]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("algo", "extra"),
    [
        ("ppo", ["--timesteps", "512", "--hyperparams", "n_steps=32", "batch_size=64", "n_epochs=2"]),
        ("sac", ["--timesteps", "400", "--hyperparams", "learning_starts=100", "batch_size=64"]),
        # HER samples only from finished episodes: 2 envs x 40 decisions (of 5 env steps) end at 80
        (
            "sac_her",
            ["--timesteps", "200", "--hyperparams", "n_envs=2", "learning_starts=100", "batch_size=64"],
        ),
    ],
)
def test_train_each_algorithm_end_to_end(tmp_path: Path, algo: str, extra: list[str]) -> None:
    summary = _train(tmp_path, algo, extra)
    result = summary["result"]
    assert isinstance(result, dict)
    run = Path(str(result["run_dir"]))
    assert result["env_steps"] >= 400 and result["wall_time"] > 0
    # Checkpoints, TensorBoard events, the eval curve on the fixed suite, the VecNormalize statistics.
    assert list(run.glob("rl_model_*_steps.zip"))
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    rows = list(csv.DictReader(open(run / "curve.csv")))
    assert len(rows) >= 1 and all(0.0 <= float(r["success_rate"]) <= 1.0 for r in rows)
    assert (run / "best_model.zip").is_file() and (run / "best_vecnormalize.pkl").is_file()
    # The trained model runs behind the shared interface on the physical env.
    env = gym.make("ReachBoom-v0")
    pol = LearnedPolicy.from_env(env, run / "best_model.zip")
    obs, _ = env.reset(seed=0)
    a, _ = pol.predict(obs)
    assert a.shape == (3,) and np.all(np.abs(a) <= env.unwrapped.config.u_max_array)


@pytest.mark.slow
def test_fixed_eval_suite_scores_the_same_goals(tmp_path: Path) -> None:
    """The eval env is re-seeded before every evaluation: the same goals each time."""
    from studies.training import TrainConfig, train

    res = train(
        TrainConfig(
            algo="sac",
            timesteps=300,
            log_folder=str(tmp_path),
            tensorboard="",
            eval_freq=100,
            eval_episodes=2,
            save_freq=-1,
            # No learning and no running normalization: the policy is fixed, so must be its scores.
            overrides={"learning_starts": 1000, "normalize": False},
            progress=False,
        )
    )
    rows = list(csv.DictReader(open(Path(res.run_dir) / "curve.csv")))
    assert len(rows) == 3
    assert len({(r["mean_reward"], r["mean_ep_length"]) for r in rows}) == 1


CONFS = [None] if os.environ.get("REACHBOOM_BUDGET", "full") == "small" else [None, "installed"]


@pytest.mark.slow
@pytest.mark.parametrize("conf", CONFS)
def test_rl_zoo_cli_trains_on_reachboom(tmp_path: Path, conf: str | None) -> None:
    """RL Zoo's default SAC hyperparameters, and (full budget) the project's YAML by its printed path."""
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", "ReachBoom-v0"]
    cmd += ["--gym-packages", "reachboom_gym", "-n", "300", "-f", str(tmp_path), "--eval-freq", "-1"]
    cmd += ["--seed", "0", "--num-threads", "1", "-params", "learning_starts:100"]
    if conf is not None:  # the documented command: the YAML path the installed package prints
        path = subprocess.run(
            [sys.executable, "-m", "studies.hyperparams", "sac"], capture_output=True, text=True, check=True
        ).stdout.strip()
        cmd += ["--conf-file", path]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert list(tmp_path.glob("sac/ReachBoom-v0_1/ReachBoom-v0.zip"))


def test_bad_algo_raises() -> None:
    from studies.training import TrainConfig

    with pytest.raises(ValueError, match="unknown algo"):
        TrainConfig(algo="dqn")
    with pytest.raises(ValueError, match="max_minutes"):
        TrainConfig(max_minutes=0)


def test_hyperparams_ship_with_the_package() -> None:
    """The default YAML lives inside ``studies`` (package data), so an installed wheel can train."""
    from importlib.resources import files

    from studies.training import HYPERPARAMS_DIR

    for algo in ("ppo", "sac"):
        res = files("studies") / "hyperparams" / f"{algo}.yml"
        assert res.is_file(), res
        assert (HYPERPARAMS_DIR / f"{algo}.yml").is_file()
