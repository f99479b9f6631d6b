"""Splice generated results into README.md and the docs/*.md pages, so their tables are never typed by hand.

Two kinds of block, on any page:

- ``<!-- results:NAME -->`` ... ``<!-- /results:NAME -->`` is replaced by ``docs/results/NAME.md`` (written
  by the scripts that measure it, with links relative to the repository root); its relative links are
  rebased onto the page's folder, so a fragment reads the same in README.md and in docs/.
- ``<!-- headline -->`` ... ``<!-- /headline -->`` is replaced by the headline-results table, computed here
  from ``docs/results/*.json`` (and the verdict column of ``docs/results/paper_claims.md``).

``--check`` writes nothing: it exits 1 when a page is out of date, a page has other than one ``#``
heading, a spliced fragment brings its own ``#`` heading, or a relative link points at no file.

Usage: ``python scripts/update_readme.py [--check] [--root REPO] [PAGE.md ...]`` (default pages: README.md
and docs/*.md).
"""

from __future__ import annotations

import argparse
import json
import posixpath
import re
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # this checkout's packages (the headline reads studies.robustness)

BLOCK = re.compile(r"(<!-- results:(?P<name>[\w./-]+) -->\n)(?P<body>.*?)(<!-- /results:(?P=name) -->)", re.S)
HEADLINE = re.compile(r"(<!-- headline -->\n)(?P<body>.*?)(<!-- /headline -->)", re.S)
#: A markdown link or image target: ``](target)`` (no spaces in our targets).
LINK = re.compile(r"\]\((?P<target>[^)\s]+)\)")
FENCE = re.compile(r"^(```|~~~)")


def rebase_links(text: str, page_dir: str) -> str:
    """``text`` with every relative link target (written relative to the repository root) made relative
    to ``page_dir`` (the page's folder, relative to the root, e.g. ``"docs"``; ``"."`` changes nothing).
    URLs, anchors (``#x``) and absolute paths are kept."""
    if page_dir in ("", "."):
        return text

    def fix(m: re.Match[str]) -> str:
        target = m["target"]
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith(("#", "/")):
            return m.group(0)
        path, sep, frag = target.partition("#")
        return f"]({posixpath.relpath(path, page_dir)}{sep}{frag})"

    return LINK.sub(fix, text)


def splice(readme: str, results_dir: Path, page_dir: str = ".") -> tuple[str, list[str]]:
    """Page text with every results block filled from ``results_dir``; and the names missing there.

    Args:
        readme: the page's text.
        results_dir: folder holding ``NAME.md`` files.
        page_dir: the page's folder relative to the repository root (links are rebased onto it).
    """
    missing: list[str] = []

    def fill(m: re.Match[str]) -> str:
        path = results_dir / f"{m['name']}.md"
        if not path.exists():
            missing.append(m["name"])
            return m.group(0)
        body = rebase_links(path.read_text().rstrip("\n") + "\n", page_dir)
        return f"{m.group(1)}{body}{m.group(4)}"

    return BLOCK.sub(fill, readme), missing


# ------------------------------------------------------------------------------------ headline table
def _load(results_dir: Path, name: str) -> Any:
    return json.loads((results_dir / name).read_text())


def _pct(rate: float) -> str:
    return f"{100 * rate:.0f} %"


def _demo(results_dir: Path) -> str:
    parts = []
    for name, m in _load(results_dir, "demo/demo.json")["metrics"].items():
        reach = (
            f"{m['time_to_goal_mean']:.1f} s"
            if m["success_rate"] == 1
            else f"{_pct(m['success_rate'])} success"
        )
        beyond = m["limit_violation_steps"]
        parts.append(f"{name} {reach}" + (f" ({beyond} steps beyond the actuator limits)" if beyond else ""))
    return "time to the goal: " + ", ".join(parts)


def _evaluation(results_dir: Path) -> str:
    metrics = _load(results_dir, "evaluation.json")["metrics"]
    eps = "/".join(str(n) for n in sorted({m["episodes"] for m in metrics.values()}))
    success = ", ".join(f"{name} {_pct(m['success_rate'])}" for name, m in metrics.items())
    clean = [name for name, m in metrics.items() if m["constraint_violation_steps"] == 0]
    return (
        f"{eps} seeded goals, success: {success}; no step beyond any limit (actuators, joint range, "
        f"joint speeds): {', '.join(clean) or 'none'}"
    )


def _paper(results_dir: Path) -> str:
    verdicts: dict[str, int] = {}
    for line in (results_dir / "paper_claims.md").read_text().splitlines():
        m = re.match(r"^\|.*\| \*\*(?P<v>[a-z ]+)\*\* \|$", line)
        if m:
            verdicts[m["v"]] = verdicts.get(m["v"], 0) + 1
    counts = ", ".join(f"{v} {n}" for v, n in verdicts.items())
    return f"{sum(verdicts.values())} claims checked in code: {counts}"


def _torque(results_dir: Path) -> str:
    summary = _load(results_dir, "torque.json")["summary"]["default"]
    scp = ", ".join(f"{g} {_pct(s['rate'])}" for g, s in summary.items())
    cases = "/".join(str(n) for n in sorted({s["cases"] for s in summary.values()}))
    out = "/".join(str(n) for n in sorted({s.get("out_of_reach", 0) for s in summary.values()}))
    mpc = _load(results_dir, "torque_mpc.json")
    closed = ", ".join(f"{g} {sum(e['success'] for e in eps)} / {len(eps)}" for g, eps in mpc.items())
    return (
        f"SCP converged on the reachable of {cases} random tasks ({out} out of reach at the speed limits): "
        f"{scp}; MPC at the goal within the limits: {closed}"
    )


def _robustness(results_dir: Path) -> str:
    from studies.robustness import meets_target

    cells = [
        c for c in _load(results_dir, "robustness.json")["cells"] if c.get("grid", "default") == "default"
    ]
    pols = dict.fromkeys(c["policy"] for c in cells if c["policy"].startswith("mpc"))
    met = {p: sum(meets_target(c) for c in cells if c["policy"] == p) for p in pols}
    totals = {sum(c["policy"] == p for c in cells) for p in pols}
    per = ", ".join(f"{p} {n}" for p, n in sorted(met.items(), key=lambda kv: -kv[1]))
    return (
        f"envelope cells (of {'/'.join(map(str, sorted(totals)))}) with >= 95 % success and zero "
        f"violations of any kind: {per}"
    )


def _learned(results_dir: Path) -> str:
    data = _load(results_dir, "learned.json")
    metrics, comp = data["metrics"], data["comparisons"]
    per = ", ".join(f"{n} {_pct(metrics[n]['success_rate'])}" for n in data["training"])
    # the distilled student computes every step (the RL models hold their actions between decisions,
    # so their per-step medians are held steps): its ratio is the one with a target (issue 19)
    model = "distilled_mpc" if "distilled_mpc" in comp else max(
        data["training"], key=lambda n: comp[n]["compute_speedup_vs_mpc_median"]
    )
    speed = f"{comp[model]['compute_speedup_vs_mpc_median']:.0f}x faster than SCP-MPC per step"
    bench = results_dir / "benchmark.json"  # the interleaved measurement of scripts/benchmark.py, if any
    rows = json.loads(bench.read_text())["rows"] if bench.is_file() else []
    name = f"{model}: MPC warm step / {model} step"
    ratio = [r for r in rows if r["suite"] == "learned" and r["name"] == name]
    if ratio:
        speed = f"{ratio[0]['value']:.0f}x less compute per step than SCP-MPC's warm step (benchmark.py)"
    return (
        f"{data['suite']['goals']} held-out goals, success: {per} (SCP-MPC "
        f"{_pct(metrics['mpc']['success_rate'])}); {model} needs {speed}"
    )


def _benchmarks(results_dir: Path) -> str:
    rows = [r for r in _load(results_dir, "benchmark.json")["rows"] if r.get("ok") is not None]
    missed = [f"{r['suite']}: {r['name']}" for r in rows if not r["ok"]]
    text = f"{sum(bool(r['ok']) for r in rows)} / {len(rows)} targets met"
    return text + (f"; missed: {'; '.join(missed)}" if missed else "")


#: Headline rows: (what, builder from the results folder, the page it summarises, relative to the root).
HEADLINE_ROWS: tuple[tuple[str, Callable[[Path], str], str], ...] = (
    ("the demo: the paper's reach task in `ReachBoom-v0`", _demo, "README.md#quickstart"),
    ("evaluation of SCP, SCP-MPC and PD", _evaluation, "docs/evaluation.md"),
    ("the paper's claims (§5, §6)", _paper, "docs/paper.md"),
    ("torque-model SCP and MPC", _torque, "docs/torque.md"),
    ("robustness of the SCP-MPC variants", _robustness, "docs/robustness.md"),
    ("learned policies (RL baselines, distilled MPC)", _learned, "docs/learned.md"),
    ("speed benchmarks", _benchmarks, "docs/benchmarks.md"),
)


def headline(results_dir: Path) -> str:
    """The headline-results table (markdown, links relative to the root) from ``results_dir``'s files."""
    from studies.report import Column, markdown_table

    rows = [
        {"result": what, "measured": build(results_dir), "page": f"[{Path(page.split('#')[0]).stem}]({page})"}
        for what, build, page in HEADLINE_ROWS
    ]
    intro = "Computed by `scripts/update_readme.py` from `docs/results/`; each page has the full tables."
    columns: list[Column] = [("result", "result"), ("measured", "measured"), ("page", "page")]
    return "\n".join([intro, "", *markdown_table(rows, columns)]) + "\n"


def fill_headline(text: str, results_dir: Path, page_dir: str = ".") -> str:
    """``text`` with its headline block (if any) filled by :func:`headline`."""
    if not HEADLINE.search(text):
        return text
    body = rebase_links(headline(results_dir), page_dir)
    return HEADLINE.sub(lambda m: f"{m.group(1)}{body}{m.group(3)}", text)


# ------------------------------------------------------------------------------------------- checks
def _outside_fences(text: str) -> Iterable[str]:
    inside = False
    for line in text.splitlines():
        if FENCE.match(line):
            inside = not inside
        elif not inside:
            yield line


def h1_headings(text: str) -> list[str]:
    """The ``# `` (top-level) heading lines of markdown ``text``, code blocks left out."""
    return [ln for ln in _outside_fences(text) if ln.startswith("# ")]


def broken_links(text: str, page: Path, root: Path) -> list[str]:
    """Relative link targets of ``page`` (text ``text``) that name no file or folder under ``root``."""
    bad = []
    for m in LINK.finditer("\n".join(_outside_fences(text))):
        target = m["target"].partition("#")[0]
        if not target or re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("/"):
            continue
        if not (page.parent / target).exists():
            bad.append(target)
    return bad


def page_problems(page: Path, text: str, root: Path, results_dir: Path) -> list[str]:
    """What is wrong with a page's structure: not one ``#`` heading, a spliced fragment with a ``#``
    heading of its own, a relative link to nothing."""
    rel = page.relative_to(root).as_posix()
    problems = []
    heads = h1_headings(text)
    if len(heads) != 1:
        problems.append(f"{rel}: {len(heads)} top-level '# ' headings, want 1: {heads}")
    for m in BLOCK.finditer(text):
        frag = results_dir / f"{m['name']}.md"
        if frag.exists() and h1_headings(frag.read_text()):
            problems.append(f"{frag.relative_to(root).as_posix()}: a fragment must not bring a '# ' heading")
    problems += [f"{rel}: broken link {t!r}" for t in dict.fromkeys(broken_links(text, page, root))]
    return problems


def default_pages(root: Path) -> list[Path]:
    """README.md and every docs/*.md page (not docs/results/, which holds the fragments)."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def render(page: Path, root: Path, results_dir: Path) -> tuple[str, list[str]]:
    """The up-to-date text of ``page``, and the results blocks it names that ``results_dir`` lacks."""
    page_dir = page.parent.relative_to(root).as_posix()
    text, missing = splice(page.read_text(), results_dir, page_dir)
    return fill_headline(text, results_dir, page_dir), missing


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page is out of date")
    ap.add_argument("--root", type=Path, default=ROOT, help="repository root (default: this repository)")
    ap.add_argument("pages", nargs="*", type=Path, help="pages to update (default: README.md, docs/*.md)")
    args = ap.parse_args(argv)
    root = args.root.resolve()
    results_dir = root / "docs" / "results"
    pages = [p.resolve() for p in args.pages] or default_pages(root)
    stale, problems = [], []
    for page in pages:
        if not page.is_file() or not page.is_relative_to(root):
            ap.error(f"page {page} is not a file under the root {root}")
        new, missing = render(page, root, results_dir)
        problems += [
            f"{page.relative_to(root)}: no docs/results/{name}.md for block {name!r}" for name in missing
        ]
        problems += page_problems(page, new, root, results_dir)
        if new != page.read_text():
            stale.append(page)
            if not args.check:
                page.write_text(new)
    for p in problems:
        print(f"error: {p}", file=sys.stderr)
    names = ", ".join(str(p.relative_to(root)) for p in stale)
    if args.check:
        if stale:
            print(f"out of date: {names}: run python scripts/update_readme.py", file=sys.stderr)
        else:
            print(f"{len(pages)} pages up to date")
        return 1 if stale or problems else 0
    print(f"updated {names}" if stale else f"{len(pages)} pages already up to date")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
