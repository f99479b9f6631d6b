"""Train an RL baseline (PPO, SAC, or SAC + HER) on ReachBoom through RL Zoo.

A thin front over :func:`policies.training.train` (which drives ``rl_zoo3``'s ExperimentManager):
hyperparameters come from ``policies/hyperparams/<algo>.yml``; the run folder gets the model, checkpoints,
TensorBoard logs, ``curve.csv`` (success on a fixed seeded goal suite vs env steps) and
``train_summary.json`` (wall time, env steps).

Examples:
    python scripts/train.py --algo sac --seed 0 --max-minutes 30
    python scripts/train.py --algo sac_her --timesteps 200000
    python scripts/train.py --algo ppo --timesteps 500 --eval-freq 250 --eval-episodes 2  # smoke
    python scripts/train.py --algo sac --export-from runs/sac/ReachBoom-v0_1 --ship policies/models/sac
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from policies.training import ALGORITHMS, EVAL_SUITE_SEED, TrainConfig, export_model, train  # noqa: E402


def _kv(items: list[str] | None) -> dict[str, object]:
    """``["key=value", ...]`` -> dict, values parsed as Python literals when possible."""
    out: dict[str, object] = {}
    for item in items or []:
        if "=" not in item:
            raise SystemExit(f"expected key=value, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            out[key] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            out[key] = raw
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=sorted(ALGORITHMS), default="sac")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int, default=None, help="env-step budget (default: the YAML's)")
    p.add_argument("--max-minutes", type=float, default=None, help="wall-clock budget, minutes")
    p.add_argument("--log-folder", default="runs")
    p.add_argument("--tensorboard", default="runs/tb", help='TensorBoard folder ("" disables it)')
    p.add_argument("--eval-freq", type=int, default=10_000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=50, help="goals in the validation suite")
    p.add_argument("--eval-seed", type=int, default=EVAL_SUITE_SEED)
    p.add_argument("--save-freq", type=int, default=50_000, help="env steps between checkpoints (-1: none)")
    p.add_argument(
        "--conf-file",
        default=None,
        help="hyperparameter YAML (default: the shipped policies/hyperparams/<algo>.yml)",
    )
    p.add_argument("--hyperparams", nargs="*", help="overrides, key=value (Python literals)")
    p.add_argument("--env-kwargs", nargs="*", help="env keyword arguments, key=value")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--verbose", type=int, default=0)
    p.add_argument("--checkpoint-minutes", type=float, nargs="*", default=[], help="wall-clock checkpoints")
    p.add_argument("--ship", metavar="DIR", help="after training, export the best model to this folder")
    p.add_argument("--export-from", metavar="RUN_DIR", help="no training: export RUN_DIR's model to --ship")
    p.add_argument("--name", help="model name in tables (default: --algo)")
    p.add_argument("--which", default="best", help="checkpoint to ship: best, final, wallclock_<m>min")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    if a.export_from:
        if not a.ship:
            raise SystemExit("--export-from needs --ship DIR")
        print(f"exported {export_model(a.export_from, a.ship, a.name or a.algo, a.which)}")
        return 0
    cfg = TrainConfig(
        algo=a.algo,
        seed=a.seed,
        timesteps=a.timesteps,
        max_minutes=a.max_minutes,
        log_folder=a.log_folder,
        tensorboard=a.tensorboard,
        eval_freq=a.eval_freq,
        eval_episodes=a.eval_episodes,
        eval_seed=a.eval_seed,
        save_freq=a.save_freq,
        hyperparams=a.conf_file,
        overrides=_kv(a.hyperparams),
        env_kwargs=_kv(a.env_kwargs) if a.env_kwargs else None,
        progress=not a.no_progress,
        verbose=a.verbose,
        checkpoint_minutes=tuple(a.checkpoint_minutes),
    )
    result = train(cfg)
    rows = asdict(result)
    width = max(len(k) for k in rows)
    for k, v in rows.items():
        print(f"{k:<{width}}  {v}")
    print(json.dumps({"run_dir": result.run_dir}))
    if a.ship:
        print(f"exported {export_model(result.run_dir, a.ship, a.name or a.algo, a.which)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
