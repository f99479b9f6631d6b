"""Speed and memory targets of the project: prints a table and writes JSON.

Usage: ``python scripts/benchmark.py [--budget small|full] [--suites model,env,...] [--docs] [--out FILE]``.
Each suite is a module in ``studies.benchmarks``; ratios are measured side by side in one run. Every
speed row times the path a user runs (planners and policies from ``from_env`` on the registered envs,
e.g. ``SCPPlanner.from_env(gym.make("ReachBoomTorque-v0", gravity="mars")).plan(x0, xg)``) and names
it; the torque speed rows also store the 1-minute load average they ran at.

Writes this run's rows to ``out/benchmark/rows.json`` (``--out``). At the full budget (without ``--md``)
the suites run also replace their rows in the results folder's ``benchmark.json`` and its table
``benchmark.md`` is written from all stored suites, each with its run time and load average, so one
suite can be re-measured without re-running the others; the torque suites write their own tables there
too (``torque.*``, ``torque_mpc.*``). The results folder is ``out/benchmark/`` (git-ignored) by default
and the tracked ``docs/results/`` with ``--docs`` (full budget only). ``--budget small`` is the CI
smoke run (tiny sample sizes; no tables). ``--rerender`` runs nothing: it rewrites the torque suites'
pages from the JSON stored beside them (``--docs``: in docs/results/).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from reachboom_gym import cli
from studies.benchmarks import load_suite, rerender, results_markdown, suite_names

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = Path("out/benchmark")
DOCS_DIR = ROOT / "docs" / "results"


def merge_results(store: Path, rows: list[dict], suites: dict[str, dict]) -> tuple[list[dict], dict]:
    """Replace the rows of the suites just run in the results store ``store`` (JSON), keep the others.

    Returns all rows (in :func:`suite_names` order) and the per-suite run facts; writes ``store``.
    """
    old: dict = json.loads(store.read_text()) if store.exists() else {"rows": [], "suites": {}}
    kept = [r for r in old.get("rows", []) if r["suite"] not in suites and r["suite"] in suite_names()]
    order = {name: i for i, name in enumerate(suite_names())}
    merged = sorted(kept + rows, key=lambda r: order.get(r["suite"], len(order)))  # stable within a suite
    facts = {k: v for k, v in old.get("suites", {}).items() if k in order}
    facts.update(suites)
    store.parent.mkdir(parents=True, exist_ok=True)
    store.write_text(json.dumps({"rows": merged, "suites": facts}, indent=2) + "\n")
    return merged, facts


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog=__doc__.split("\n\n", 1)[1].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--budget", choices=("small", "full"), default="full")
    ap.add_argument("--suites", default=",".join(suite_names()), help="comma-separated suite names")
    ap.add_argument("--docs", action="store_true", help="results folder docs/results/ (full budget only)")
    ap.add_argument(
        "--rerender",
        action="store_true",
        help="rewrite the suites' own pages (torque.md, torque_mpc.md) from their JSON in the results folder",
    )
    ap.add_argument("--out", type=Path, default=None, help=f"this run's rows (default {OUT_DIR}/rows.json)")
    ap.add_argument(
        "--md",
        type=Path,
        default=None,
        help="markdown table of this run only (default: the results folder's benchmark.md at --budget full)",
    )
    return ap


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Where this run writes: ``rows`` (this run), ``results`` (folder of the stored tables), ``md``."""
    results = DOCS_DIR if args.docs else OUT_DIR
    paths = {"rows": args.out if args.out is not None else OUT_DIR / "rows.json", "results": results}
    if args.md is not None or args.budget == "full":
        paths["md"] = args.md if args.md is not None else results / "benchmark.md"
    return paths


@cli.main
def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    names = [s for s in args.suites.split(",") if s]
    unknown = sorted(set(names) - set(suite_names()))
    if unknown:
        ap.error(f"unknown suites {unknown}; accepted: {suite_names()}")
    if args.docs and args.budget != "full":
        ap.error(f"--docs records the full budget's measurements; got --budget {args.budget}")
    paths = output_paths(args)
    if args.rerender:
        for name in names:
            if rerender(name, paths["results"]):
                print(f"rewrote {name}'s page in {paths['results']}")
        return 0
    # The torque suites write their tables to REACHBOOM_RESULTS (unless the caller chose a folder).
    chosen = os.environ.get("REACHBOOM_RESULTS")
    os.environ["REACHBOOM_RESULTS"] = chosen or str(paths["results"])
    try:
        return _run(names, args.budget, paths, args.md is None)
    finally:
        if chosen is None:
            del os.environ["REACHBOOM_RESULTS"]


def _run(names: list[str], budget: str, paths: dict[str, Path], merge: bool) -> int:
    """Run the suites ``names``; write the rows, and the table (merged into the store if ``merge``)."""
    out = paths["rows"]
    rows = []
    ran: dict[str, dict] = {}
    out.parent.mkdir(parents=True, exist_ok=True)
    print(f"{'suite':<10} {'benchmark':<58} {'value':>12} {'unit':<8} {'target':<14} ok")
    for name in names:
        t0 = time.perf_counter()
        ran[name] = {
            "when": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
            "load": os.getloadavg()[0],
        }
        for r in load_suite(name)(budget):
            rows.append(r)
            ok = {True: "yes", False: "NO", None: "-"}[r["ok"]]
            print(
                f"{r['suite']:<10} {r['name']:<58} {r['value']:>12.4g} {r['unit']:<8} {r['target']:<14} {ok}"
            )
            out.write_text(json.dumps({"budget": budget, "rows": rows}, indent=2))
        print(f"# suite {name} took {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    meta = {"python": platform.python_version(), "machine": platform.machine(), "budget": budget}
    meta["cores"] = os.cpu_count()
    out.write_text(json.dumps({**meta, "rows": rows}, indent=2))
    md = paths.get("md")
    if md is not None:
        table_rows, facts = rows, ran
        if merge:  # the README's table: this run's suites replace theirs, the rest are kept
            table_rows, facts = merge_results(md.with_suffix(".json"), rows, ran)
        md.parent.mkdir(parents=True, exist_ok=True)
        md.write_text(results_markdown(table_rows, {**meta, "suites": facts}))
        print(f"wrote {md}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
