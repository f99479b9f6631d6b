"""Reproduce the paper's experiments (§5-§6): Fig. 3-8 and 10-11 equivalents and a claims table.

Runs the SCP limit study (strict / moderate / lenient), the PD comparison and, when the hardware stack is
installed, the rock-grasp replay on the emulated motors; checks every claim of the paper and writes
``DIR/results.json``, ``DIR/paper_claims.md`` and ``DIR/paper_fig*.png`` (``--out DIR``, default
``out/paper/``, git-ignored). With ``--docs`` the table and figures also go to the tracked
``docs/results/paper_claims.md`` and ``docs/figures/`` (spliced into the docs by
``scripts/update_readme.py``, block ``<!-- results:paper_claims -->``).

Usage: ``python scripts/reproduce_paper.py [--out out/paper] [--docs] [--no-hardware]
[--timing-solvers SOLVER ...]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reachboom_gym import cli
from studies.reproduction import PaperSettings, reproduce

ROOT = Path(__file__).resolve().parents[1]


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog=__doc__.split("\n\n", 1)[1].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--out", type=Path, default=Path("out/paper"), help="output folder (default out/paper)")
    ap.add_argument(
        "--docs", action="store_true", help="also write docs/results/paper_claims.md and docs/figures"
    )
    ap.add_argument(
        "--docs-root", type=Path, default=ROOT, help="repository root for --docs (default: this repo)"
    )
    hw = ap.add_mutually_exclusive_group()
    hw.add_argument(
        "--hardware", dest="hardware", action="store_true", default=None, help="require the replay"
    )
    hw.add_argument(
        "--no-hardware", dest="hardware", action="store_false", help="skip the §6 emulator replay"
    )
    ap.add_argument(
        "--timing-solvers",
        nargs="*",
        default=["cvxpy_rebuild"],
        help="further solvers timed for claim 1 (default cvxpy_rebuild, the authors' way; none: no extra)",
    )
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Where this run writes: ``{"dir": ...}``, plus ``docs_results`` and ``docs_figures`` with --docs."""
    paths = {"dir": args.out}
    if args.docs:
        paths["docs_results"] = args.docs_root / "docs" / "results" / "paper_claims.md"
        paths["docs_figures"] = args.docs_root / "docs" / "figures"
    return paths


@cli.main
def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        settings = PaperSettings(timing_solvers=tuple(s for s in args.timing_solvers if s != "none"))
    except ValueError as e:
        ap.error(str(e))
    report = reproduce(
        settings,
        out_dir=args.out,
        docs_dir=args.docs_root if args.docs else None,
        hardware=args.hardware,
        figures=not args.no_figures,
        progress=not args.quiet,
    )
    width = max(len(c.id) for c in report.claims)
    print(f"{'#':<{width}}  {'verdict':<8} the paper says")
    for c in report.claims:
        print(f"{c.id:<{width}}  {c.verdict:<8} {c.paper}")
    n = report.to_dict()["summary"]
    print(f"\n{n['holds']} hold, {n['differs']} differ, {n['not run']} not run ({report.elapsed_s:.0f} s)")
    print(f"results: {args.out / 'results.json'}\ntable: {args.out / 'paper_claims.md'}")
    for f in report.figures:
        print(f"figure: {f}")
    if args.docs:
        docs = args.docs_root / "docs"
        print(f"docs: {docs / 'results' / 'paper_claims.md'}, {docs / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
