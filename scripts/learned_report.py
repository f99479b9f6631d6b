"""Evaluate the shipped learned policies against SCP-MPC and PD on a held-out goal suite.

A thin front over :mod:`studies.learned_report`: runs the evaluation harness, writes ``learned.md``
and ``learned.json`` and the figures ``learned_curves.png`` and ``learned_paper_task.png``, prints the
table. Needs the ``rl`` extra: ``pip install -e ".[rl]"``.

Writes ``out/learned/learned.{md,json}`` and ``out/learned/figures/*.png`` (git-ignored) by default;
``--docs`` writes the tracked ``docs/results/learned.{md,json}`` and ``docs/figures/*.png`` instead;
``--out-dir DIR`` writes ``DIR/learned.*`` and ``DIR/figures/``. All models on 100 goals: ~2 min.

Examples:
    python scripts/learned_report.py                       # all shipped models, 100 goals
    python scripts/learned_report.py --goals 3 --out-dir /tmp/r --models distilled_mpc   # smoke
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from reachboom_gym import cli  # noqa: E402
from studies.learned_report import BASELINES, SHIPPED, available_models, evaluate_learned, write_report  # noqa: E402

OUT_DIR = Path("out/learned")
DOCS_DIR = ROOT / "docs" / "results"
DOCS_FIG_DIR = ROOT / "docs" / "figures"


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring)."""
    p = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog=__doc__.split("\n\n", 2)[2].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--models", nargs="+", default=None, help=f"shipped models (default: those of {SHIPPED})")
    p.add_argument("--baselines", nargs="*", default=list(BASELINES), help="registered policy names")
    p.add_argument("--goals", type=int, default=100, help="held-out goals")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--docs", action="store_true", help="write docs/results/learned.* and docs/figures/")
    where.add_argument(
        "--out-dir", type=Path, default=None, help=f"writes DIR/learned.* and DIR/figures (default {OUT_DIR})"
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (1: fastest for small nets)")
    return p


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Where this run writes: ``{"md": ..., "json": ..., "figure": ...}`` (and learned_paper_task.png)."""
    if args.docs:
        return {
            "md": DOCS_DIR / "learned.md",
            "json": DOCS_DIR / "learned.json",
            "figure": DOCS_FIG_DIR / "learned_curves.png",
        }
    out = args.out_dir if args.out_dir is not None else OUT_DIR
    figure = out / "figures" / "learned_curves.png"
    return {"md": out / "learned.md", "json": out / "learned.json", "figure": figure}


@cli.main
def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    a = p.parse_args(argv)
    if a.goals < 1:
        p.error(f"--goals must be >= 1, got {a.goals}")
    torch = cli.require("torch", "the learned-policy report")
    torch.set_num_threads(a.threads)
    models = a.models if a.models is not None else available_models()
    missing = [m for m in models if m not in available_models(models)]
    if missing:
        p.error(f"no shipped model folder for {missing} in policies/models/; accepted: {available_models()}")
    report = evaluate_learned(models, a.goals, a.baselines, progress=not a.no_progress)
    paths = output_paths(a)
    # The docs' markdown links the figure from the repository root (where the pages are spliced in).
    link = "docs/figures/learned_curves.png" if a.docs else "figures/learned_curves.png"
    write_report(report, models, paths["md"], paths["json"], paths["figure"], a.goals, figure_link=link)
    print(report.to_markdown())
    print(f"wrote {paths['md']}, {paths['json']} and {paths['figure'].parent}/learned_*.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
