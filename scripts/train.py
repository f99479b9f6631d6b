"""Train an RL baseline (PPO, SAC, or SAC + HER) on ReachBoom through RL Zoo.

A thin front over :func:`studies.training.train` (which drives ``rl_zoo3``'s ExperimentManager):
hyperparameters come from ``studies/hyperparams/<algo>.yml``; the run folder gets the model, checkpoints,
TensorBoard logs, ``curve.csv`` (success on a fixed seeded goal suite vs env steps) and
``train_summary.json`` (wall time, env steps). Needs the ``rl`` extra: ``pip install -e ".[rl]"``.

Writes the run to ``out/runs/<algo>/<env>_<n>/`` and TensorBoard logs to ``out/runs/tb`` (git-ignored)
by default (``--log-folder``, ``--tensorboard``). Nothing tracked is written unless asked: ``--ship DIR``
exports the trained model to DIR (``policies/models/<name>`` is where the shipped models live).

Examples:
    python scripts/train.py --algo sac --seed 0 --max-minutes 12
    python scripts/train.py --algo sac_her --timesteps 40000
    python scripts/train.py --algo ppo --timesteps 500 --eval-freq 250 --eval-episodes 2  # smoke
    python scripts/train.py --algo sac --export-from out/runs/sac/ReachBoom-v0_1 --ship policies/models/sac
    python scripts/train.py --algo sac --export-from RUN_SEED0 RUN_SEED1 RUN_SEED2 --ship policies/models/sac
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from reachboom_gym import cli  # noqa: E402

OUT_DIR = Path("out/runs")


def _kv(items: list[str] | None) -> dict[str, object]:
    """``["key=value", ...]`` -> dict, values parsed as Python literals when possible."""
    out: dict[str, object] = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"expected key=value, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            out[key] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            out[key] = raw
    return out


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring); imports RL Zoo (the ``rl`` extra)."""
    cli.require("rl_zoo3", "training")
    from studies.training import ALGORITHMS, EVAL_SUITE_SEED

    p = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog=__doc__.split("\n\n", 2)[2].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--algo", choices=sorted(ALGORITHMS), default="sac")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--timesteps", type=int, default=None, help="decision (agent-step) budget (default: the YAML's)"
    )
    p.add_argument("--max-minutes", type=float, default=None, help="wall-clock budget, minutes")
    p.add_argument("--log-folder", default=str(OUT_DIR), help=f"RL Zoo log folder (default {OUT_DIR})")
    p.add_argument(
        "--tensorboard",
        default=str(OUT_DIR / "tb"),
        help=f'TensorBoard folder (default {OUT_DIR}/tb; "" disables it)',
    )
    p.add_argument("--eval-freq", type=int, default=4_000, help="decisions between evaluations")
    p.add_argument("--eval-episodes", type=int, default=50, help="goals in the validation suite")
    p.add_argument("--eval-seed", type=int, default=EVAL_SUITE_SEED)
    p.add_argument("--save-freq", type=int, default=50_000, help="env steps between checkpoints (-1: none)")
    p.add_argument(
        "--conf-file",
        default=None,
        help="hyperparameter YAML (default: the shipped studies/hyperparams/<algo>.yml)",
    )
    p.add_argument("--hyperparams", nargs="*", help="overrides, key=value (Python literals)")
    p.add_argument("--env-kwargs", nargs="*", help="env keyword arguments, key=value")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--verbose", type=int, default=0)
    p.add_argument("--checkpoint-minutes", type=float, nargs="*", default=[], help="wall-clock checkpoints")
    p.add_argument("--ship", metavar="DIR", help="after training, export the best model to this folder")
    p.add_argument(
        "--export-from",
        metavar="RUN_DIR",
        nargs="+",
        help="no training: export RUN_DIR's model to --ship; several runs (seeds): the median seed's, "
        "with every seed's curve (seeds.csv)",
    )
    p.add_argument("--name", help="model name in tables (default: --algo)")
    p.add_argument("--which", default="best", help="checkpoint to ship: best, final, wallclock_<m>min")
    return p


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Where this run writes: the run's log folder, TensorBoard's (if any) and the --ship folder (if any)."""
    out = {"log_folder": Path(args.log_folder)}
    if args.tensorboard:
        out["tensorboard"] = Path(args.tensorboard)
    if args.ship:
        out["ship"] = Path(args.ship)
    return out


@cli.main
def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    from studies.training import TrainConfig, export_median, export_model, train

    if a.export_from:
        if not a.ship:
            ap.error("--export-from needs --ship DIR")
        for run in a.export_from:
            if not (Path(run) / "train_summary.json").is_file():
                ap.error(f"--export-from {run!r} is no training run (it has no train_summary.json)")
        name = a.name or a.algo
        if len(a.export_from) == 1:
            print(f"exported {export_model(a.export_from[0], a.ship, name, a.which)}")
        else:
            print(f"exported the median seed {export_median(a.export_from, a.ship, name, a.which)}")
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
