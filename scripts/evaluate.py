"""Evaluate policies on a ReachBoom env over a seeded suite of goals; writes JSON and a markdown table.

Usage: ``python scripts/evaluate.py [--env ReachBoom-v0] [--env-kwargs '{"actuator_limits": "strict"}']
[--policies pd,pd_saturated,scp,mpc] [--episodes 20] [--seed 0] [--docs | --out FILE --md FILE]``.
Policy names: see ``policies.registry.policy_names()`` (the shipped learned models are ``learned:NAME``
and need ``pip install -e ".[rl]"``). Any ReachBoom env id works, ``ReachBoomGoal-v0`` included.

Writes ``out/evaluation/evaluation.json`` and ``evaluation.md`` (git-ignored) by default; ``--docs``
writes the tracked ``docs/results/evaluation.json`` and ``.md`` instead (the documented run: the
defaults, 20 episodes, ~10 s). ``--out`` / ``--md`` name the files explicitly.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym

import reachboom_gym  # noqa: F401  (registers the envs)
from policies.evaluation import evaluate, paper_reach_suite, random_suite
from policies.learned import register_shipped_models
from policies.registry import policy_names
from reachboom_gym import cli

register_shipped_models()  # the shipped learned policies as learned:<name> (loaded only when asked for)

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = Path("out/evaluation")
DOCS_DIR = ROOT / "docs" / "results"


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], epilog=__doc__.split("\n\n", 2)[2].strip()
    )
    ap.add_argument("--env", default="ReachBoom-v0")
    ap.add_argument("--env-kwargs", default="{}", help="JSON dict of gym.make keyword arguments")
    ap.add_argument("--policies", default="pd,pd_saturated,scp,scp_paper,mpc,mpc_bare,mpc_paper")
    ap.add_argument("--episodes", type=int, default=20, help="seeded random goals (env's goal region)")
    ap.add_argument("--seed", type=int, default=0, help="first reset seed of the suite")
    ap.add_argument("--paper-task", action="store_true", help="evaluate the paper's reach task only")
    ap.add_argument("--docs", action="store_true", help=f"write {DOCS_DIR.relative_to(ROOT)}/evaluation.*")
    ap.add_argument("--out", type=Path, default=None, help=f"JSON (default {OUT_DIR}/evaluation.json)")
    ap.add_argument("--md", type=Path, default=None, help=f"markdown (default {OUT_DIR}/evaluation.md)")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Where this run writes: ``{"json": ..., "md": ...}``."""
    base = DOCS_DIR if args.docs else OUT_DIR
    return {
        "json": args.out if args.out is not None else base / "evaluation.json",
        "md": args.md if args.md is not None else base / "evaluation.md",
    }


@cli.main
def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    names = [n for n in args.policies.split(",") if n]
    unknown = sorted(set(names) - set(policy_names()))
    if unknown:
        ap.error(f"unknown policies {unknown}; accepted: {policy_names()}")
    try:
        env_kwargs = json.loads(args.env_kwargs)
    except json.JSONDecodeError as exc:
        ap.error(f"--env-kwargs is not JSON: {exc}")
    if not isinstance(env_kwargs, dict):
        ap.error(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1, got {args.episodes}")
    learned = [n for n in names if n.startswith("learned:")]
    if learned:  # fail before the other policies run, not when the first learned one loads
        cli.require("stable_baselines3", f"running {', '.join(learned)}")
    with cli.user_errors(errors=(TypeError, gym.error.Error)):  # unknown env id or keyword: one line
        gym.make(args.env, **env_kwargs).close()
    suite = paper_reach_suite() if args.paper_task else random_suite(args.episodes, args.seed)
    report = evaluate({n: n for n in names}, args.env, env_kwargs, suite, progress=not args.no_progress)
    paths = output_paths(args)
    report.write(paths["json"], paths["md"])
    print(report.to_markdown())
    print(f"wrote {paths['json']} and {paths['md']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
