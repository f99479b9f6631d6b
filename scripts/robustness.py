"""Robustness study: policies x perturbation levels x seeded goals -> JSONL cells, JSON, markdown, PNGs.

Usage::

    python scripts/robustness.py                                  # the default grids, local processes
    python scripts/robustness.py --ray-address local              # the same on a private Ray instance
    python scripts/robustness.py --ray-address HOST:PORT          # ... or on a cluster
    python scripts/robustness.py --policies mpc,pd --perturbations delay,push --goals 5 --out-dir out/r
    python scripts/robustness.py --policies mpc --perturbations none \
        --perturb delay=2,sensor_noise=0.003,param_mismatch=0.3 --perturb friction=0.25,push=0.012

Finished cells are appended to ``--cells`` (default ``<out-dir>/robustness_cells.jsonl``) as they
arrive; running the same command again resumes (``--fresh`` starts over). Learned policies:
``--learned PATH`` (repeatable), or ``learned:NAME`` in ``--policies`` (the default set has the shipped
``learned:distilled_mpc`` and ``learned:ppo``).

Three grids: the *envelope* (every perturbation at its default levels, ``--perturbations`` chooses
which, ``none`` for only the nominal cell, ``--levels`` one set of levels for all of them); the
*combined* cells, several perturbations at once (``--perturb name=level,name=level``, repeatable,
replaces the default combinations; ``--no-combined`` skips them; the parts are stacked in their
physical order whatever the order given); the breaking-point *stress grid* for ``--stress-policies``
(default: the SCP-MPC variants among ``--policies``; ``--no-stress`` or ``--levels`` skips it).

It writes ``robustness.json``, ``robustness.md`` (every metric) and ``robustness_summary.md`` (the
compact tables spliced into the docs by ``scripts/update_readme.py``) to ``--out-dir`` and the PNGs to
``--fig-dir``: by default ``out/robustness/`` and ``out/robustness/figures/`` (git-ignored); ``--docs``
writes the tracked ``docs/results/`` and ``docs/figures/`` instead (cells in the git-ignored
``docs/results/robustness_cells.jsonl``). The envelope and stress grids of 11 policies: 489 cells,
~13 min of wall time on 2 cores in the run that ``docs/results/robustness.md`` records.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from reachboom_gym import cli
from reachboom_gym.perturbations import parse_perturbations
from studies.robustness import (
    DEFAULT_COMBINED,
    DEFAULT_ENV_KWARGS,
    DEFAULT_POLICIES,
    StudyConfig,
    default_grid,
    default_stress_policies,
    run_study,
    stress_grid,
)

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = Path("out/robustness")
DOCS_DIR = ROOT / "docs" / "results"
DOCS_FIG_DIR = ROOT / "docs" / "figures"


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def build_config(args: argparse.Namespace) -> StudyConfig:
    """The study config of the parsed arguments (``ValueError`` names a bad value)."""
    grid = default_grid()
    if args.perturbations == "none":
        names: list[str] = []
    else:
        names = [n for n in args.perturbations.split(",") if n] if args.perturbations else list(grid)
    unknown = sorted(set(names) - set(grid))
    if unknown:
        raise ValueError(f"unknown perturbations {unknown}; accepted: {sorted(grid)} or none")
    chosen = {n: (args.levels if args.levels else grid[n]) for n in names}
    policies = [p for p in args.policies.split(",") if p] + [f"learned:{p}" for p in args.learned]
    stress = {} if args.levels or args.no_stress else {n: v for n, v in stress_grid().items() if n in names}
    if args.stress_policies is None:
        stress_policies = list(default_stress_policies(policies))
    else:
        stress_policies = [p for p in args.stress_policies.split(",") if p]
    combined = [tuple(parse_perturbations(t)) for t in args.perturb] if args.perturb else DEFAULT_COMBINED
    env_kwargs = dict(DEFAULT_ENV_KWARGS)
    if args.gravity is not None:
        env_kwargs["gravity"] = args.gravity
    return StudyConfig(
        policies=tuple(policies),
        grid=chosen,
        stress_grid=stress if stress_policies else {},
        stress_policies=tuple(stress_policies),
        combined=() if args.no_combined else tuple(combined),
        goals=args.goals,
        goal_seed=args.goal_seed,
        perturbation_seed=args.perturbation_seed,
        env_kwargs=env_kwargs,
    )


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog=__doc__.split("\n\n", 1)[1].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--policies", default=",".join(DEFAULT_POLICIES), help="comma-separated registered names")
    ap.add_argument(
        "--learned", action="append", default=[], help="a learned model (path or shipped name), repeatable"
    )
    ap.add_argument(
        "--stress-policies", default=None, help="policies of the stress grid (default: the MPC variants run)"
    )
    ap.add_argument("--no-stress", action="store_true", help="skip the breaking-point stress grid")
    ap.add_argument("--perturbations", default="", help="comma-separated (default: all; none: no envelope)")
    ap.add_argument("--levels", type=_floats, default=None, help="levels for every chosen perturbation")
    ap.add_argument(
        "--perturb",
        action="append",
        default=[],
        metavar="NAME=LEVEL,...",
        help="a combined cell, e.g. delay=2,sensor_noise=0.003 (repeatable; replaces the default ones)",
    )
    ap.add_argument("--no-combined", action="store_true", help="skip the combined cells")
    ap.add_argument("--goals", type=int, default=20)
    ap.add_argument("--goal-seed", type=int, default=0)
    ap.add_argument("--perturbation-seed", type=int, default=0)
    ap.add_argument("--gravity", default=None, help="env gravity preset (default: mars)")
    ap.add_argument("--workers", type=int, default=None, help="processes / Ray CPUs (default: CPU count)")
    ap.add_argument("--ray-address", default=None, help="local | auto | HOST:PORT (default: local processes)")
    ap.add_argument(
        "--docs", action="store_true", help="write docs/results/robustness*.{json,md} and docs/figures/*.png"
    )
    ap.add_argument("--out-dir", type=Path, default=None, help=f"robustness.json and .md (default {OUT_DIR})")
    ap.add_argument(
        "--cells", type=Path, default=None, help="JSONL of cells (default <out-dir>/robustness_cells.jsonl)"
    )
    ap.add_argument("--fig-dir", type=Path, default=None, help="PNGs (default <out-dir>/figures)")
    ap.add_argument(
        "--summary-root",
        type=Path,
        default=Path("."),
        help="folder the summary's links are relative to (README.md's; default .)",
    )
    ap.add_argument("--fresh", action="store_true", help="discard finished cells and start over")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Where this run writes: ``{"dir": ..., "figures": ..., "cells": ...}``."""
    out = args.out_dir if args.out_dir is not None else DOCS_DIR if args.docs else OUT_DIR
    figs = args.fig_dir if args.fig_dir is not None else DOCS_FIG_DIR if args.docs else out / "figures"
    cells = args.cells if args.cells is not None else out / "robustness_cells.jsonl"
    return {"dir": out, "figures": figs, "cells": cells}


def _console_order(cell: tuple[str, float | None]) -> tuple[bool, bool, str, float]:
    name, lv = cell
    return (name != "nominal", lv is None, name, 0.0 if lv is None else lv)


@cli.main
def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    cfg = build_config(args)  # a bad value: ValueError, one line through cli.main
    learned = [p for p in cfg.policies if p.startswith("learned:")]
    if learned:  # fail before the study starts, not at its first learned cell
        cli.require("stable_baselines3", f"running {', '.join(learned)}")
    paths = output_paths(args)
    cells_path = paths["cells"]
    if args.fresh and cells_path.exists():
        cells_path.unlink()
    t0 = time.perf_counter()
    study = run_study(
        cfg, cells_path, workers=args.workers, ray_address=args.ray_address, progress=not args.no_progress
    )
    wall = time.perf_counter() - t0
    out_dir = paths["dir"]
    written = study.write(
        out_dir / "robustness.json",
        out_dir / "robustness.md",
        paths["figures"],
        wall,
        summary_path=out_dir / "robustness_summary.md",
        summary_root=ROOT if args.docs and args.summary_root == Path(".") else args.summary_root,
    )
    cells = sorted({(r["perturbation"], r["level"]) for r in study.rows}, key=_console_order)
    width = max(18, *(len(n) + 2 for n, _ in cells))
    print(f"{'perturbation':<{width}}{'level':>8}  " + "  ".join(f"{p[:16]:>16}" for p in cfg.policies))
    for name, lv in cells:
        vals = []
        for p in cfg.policies:
            try:
                r = study.row(p, name, lv)
            except KeyError:  # a stress cell of a policy not on the stress grid
                vals.append("–")
                continue
            bad = round(r["failure_rate"] * r["episodes"])
            vals.append(f"{r['success_rate']:>6.0%} viol{bad:>3d}")
        print(f"{name:<{width}}{'' if lv is None else f'{lv:g}':>8}  " + "  ".join(f"{v:>16}" for v in vals))
    print(f"{len(study.rows)} cells in {wall:.1f} s; wrote " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
