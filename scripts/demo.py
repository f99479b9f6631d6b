"""The main job: the paper's reach task, SCP open loop vs SCP-MPC vs PD; table, JSON and PNG plots.

Usage: ``python scripts/demo.py [--limits moderate] [--duration 20] [--horizon 10] [--docs | --out-dir DIR]``.

Writes ``demo.md``, ``demo.json`` and three PNGs to ``out/demo/`` (git-ignored) by default; ``--docs``
writes them to the tracked ``docs/results/demo/`` instead. ``--out-dir`` names the folder explicitly.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from reachboom_gym import cli
from studies.demo import DemoConfig, run_demo

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = Path("out/demo")
DOCS_DIR = ROOT / "docs" / "results" / "demo"


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], epilog=__doc__.split("\n\n", 2)[2].strip()
    )
    ap.add_argument("--limits", choices=("strict", "moderate", "lenient"), default="moderate")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time per policy, s (> 0)")
    ap.add_argument("--horizon", type=float, default=10.0, help="SCP / MPC horizon, s (paper: 10)")
    ap.add_argument("--docs", action="store_true", help=f"write to {DOCS_DIR.relative_to(ROOT)}/")
    ap.add_argument("--out-dir", type=Path, default=None, help=f"output folder (default {OUT_DIR})")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Where this run writes: ``{"dir": ...}``."""
    return {"dir": args.out_dir if args.out_dir is not None else DOCS_DIR if args.docs else OUT_DIR}


@cli.main
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = DemoConfig(output_paths(args)["dir"], args.limits, args.duration, args.horizon, not args.no_plots)
    result = run_demo(cfg, progress=not args.no_progress)
    p = result.plan
    print(
        f"SCP plan: {p['status']} in {p['iterations']} iterations, J = {p['cost']:.6g}, "
        f"{p['solve_time_ms']:.1f} ms ({p['solver']})\n"
    )
    print(result.report.to_markdown())
    for f in result.files:
        print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
