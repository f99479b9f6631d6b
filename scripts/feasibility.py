"""Which goals the XL430-driven boom can hold (and so reach quasi-statically) under each gravity preset.

Usage: ``python scripts/feasibility.py [--gravity earth,mars,moon,zero] [--grid 91] [--docs | --out DIR]``.
For every boom direction (azimuth, elevation) it computes the longest boom length whose gravity load
the actuators can hold at rest (XL430 stall torque on the gimbals, boom force limit, and the static
bending moment below the buckling moment; :func:`reachboom_gym.model.safety.max_holdable_length`).
A goal at or below that length is also reachable from the retracted start (rotate retracted, then
extend: every point of that path is holdable). Writes ``feasibility.png`` (one map per preset) and
``feasibility.{json,md}`` and prints a table.

Writes to ``out/feasibility/`` (git-ignored) by default; ``--docs`` writes the tracked
``docs/results/feasibility.{png,json,md}`` instead; ``--out DIR`` any folder. A few seconds.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from reachboom_gym import cli
from reachboom_gym.model import GRAVITY_PRESETS, BoomParams, inverse_kinematics
from reachboom_gym.model.safety import is_holdable, max_holdable_length
from reachboom_gym.plotting import save_figure
from studies.report import Column, markdown_table

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = Path("out/feasibility")
DOCS_DIR = ROOT / "docs" / "results"
PAPER_GOAL = np.array([0.5, 0.5, 1.5])


def feasibility_map(gravity: str, grid: int, samples: int = 20000, seed: int = 0) -> dict[str, Any]:
    """Holdable reach over directions for one preset, plus workspace fractions (Monte Carlo)."""
    params = BoomParams.with_gravity(gravity)
    az = np.linspace(-np.pi, np.pi, 2 * grid - 1)
    el = np.linspace(-np.pi / 2, np.pi / 2, grid)
    azz, ell = np.meshgrid(az, el)
    dirs = np.stack((np.cos(ell) * np.cos(azz), np.cos(ell) * np.sin(azz), np.sin(ell)), axis=-1)
    q = inverse_kinematics(dirs * params.d_max, params)
    in_range = np.all((q >= params.q_min) & (q <= params.q_max), axis=-1)
    d_hold = np.where(in_range, max_holdable_length(q[..., 0], q[..., 1], params), np.nan)
    d_hold_tau = np.where(in_range, max_holdable_length(q[..., 0], q[..., 1], params, bending=False), np.nan)
    # volume fraction of the reachable shell [d_min, d_max] that is holdable (uniform in volume)
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(samples, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    r = np.cbrt(rng.uniform(params.d_min**3, params.d_max**3, samples))
    qs = inverse_kinematics(v * r[:, None], params)
    qg = inverse_kinematics(PAPER_GOAL, params)
    horiz = np.abs(el) < 1e-9
    return {
        "gravity": gravity,
        "g": params.gravity,
        "azimuth": az,
        "elevation": el,
        "d_hold": d_hold,
        "d_hold_torque_only": d_hold_tau,
        "holdable_fraction": float(np.mean(is_holdable(qs, params))),
        "holdable_fraction_torque_only": float(np.mean(is_holdable(qs, params, bending=False))),
        "horizontal_reach_min": float(np.nanmin(d_hold[horiz])),
        "paper_goal_holdable": bool(is_holdable(qg, params)),
        "paper_goal_reach": float(max_holdable_length(qg[0], qg[1], params)),
        "paper_goal_length": float(qg[2]),
    }


def _plot(maps: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 3.6), squeeze=False)
    pg = PAPER_GOAL / np.linalg.norm(PAPER_GOAL)
    for ax, m in zip(axes[0], maps, strict=True):
        im = ax.pcolormesh(
            np.degrees(m["azimuth"]),
            np.degrees(m["elevation"]),
            m["d_hold"],
            vmin=0,
            vmax=2.0,
            shading="auto",
        )
        ax.contour(np.degrees(m["azimuth"]), np.degrees(m["elevation"]), m["d_hold"], [1.0, 1.5], colors="w")
        ax.plot(np.degrees(np.arctan2(pg[1], pg[0])), np.degrees(np.arcsin(pg[2])), "r*", ms=10)
        ax.set_title(f"{m['gravity']} (g = {m['g']:.3g}); {100 * m['holdable_fraction']:.0f} % of volume")
        ax.set_xlabel("azimuth (deg)")
        ax.set_ylabel("elevation (deg)")
    fig.colorbar(im, ax=axes[0].tolist(), label="longest holdable boom length (m)")
    fig.suptitle("Goals holdable at rest with XL430 torques and the buckling limit (grey: joint range)")
    save_figure(fig, path, bbox_inches="tight")


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], epilog=__doc__.split("\n\n")[-1].strip()
    )
    ap.add_argument("--gravity", default=",".join(GRAVITY_PRESETS), help="comma-separated presets")
    ap.add_argument("--grid", type=int, default=91, help="elevation samples (azimuth gets 2x)")
    ap.add_argument("--samples", type=int, default=20000, help="Monte Carlo goals for volume fractions")
    ap.add_argument("--docs", action="store_true", help=f"write to {DOCS_DIR.relative_to(ROOT)}/")
    ap.add_argument("--out", type=Path, default=None, help=f"output folder (default {OUT_DIR})")
    return ap


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Where this run writes: ``{"dir": ...}`` (feasibility.png, .json, .md)."""
    return {"dir": args.out if args.out is not None else DOCS_DIR if args.docs else OUT_DIR}


def _yes_no(v: bool) -> str:
    return "yes" if v else "no"


COLUMNS: list[Column] = [
    ("gravity", "gravity"), ("g (m/s^2)", "g", ".3g"),
    ("holdable volume", "holdable_fraction", lambda v: f"{100 * v:.1f} %"),
    ("(torque only)", "holdable_fraction_torque_only", lambda v: f"{100 * v:.1f} %"),
    ("min horizontal reach (m)", "horizontal_reach_min", ".2f"),
    ("paper goal", "paper_goal_holdable", _yes_no),
]  # fmt: skip


def render(summary: list[dict]) -> str:
    """``feasibility.md`` from the rows of ``feasibility.json``."""
    lines = [
        "## Feasibility: goals holdable at rest (and quasi-statically reachable from the retracted start)",
        "",
        "XL430 stall torque 1.5 N*m on both gimbals, boom force 55 N, buckling moment "
        f"{BoomParams().bending_moment_max} N*m. Generated by `python scripts/feasibility.py`.",
        "",
    ]
    return "\n".join(lines + markdown_table(summary, COLUMNS)) + "\n"


@cli.main
def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    out = output_paths(args)["dir"]
    presets = [g for g in args.gravity.split(",") if g]
    bad = sorted(set(presets) - set(GRAVITY_PRESETS))
    if bad:
        ap.error(f"unknown gravity presets {bad}; accepted: {sorted(GRAVITY_PRESETS)}")
    if args.grid < 3:
        ap.error(f"--grid must be >= 3, got {args.grid}")
    if args.samples < 1:
        ap.error(f"--samples must be >= 1, got {args.samples}")
    maps = [feasibility_map(g, args.grid, args.samples) for g in presets]
    out.mkdir(parents=True, exist_ok=True)
    _plot(maps, out / "feasibility.png")
    keys = (
        "gravity",
        "g",
        "holdable_fraction",
        "holdable_fraction_torque_only",
        "horizontal_reach_min",
        "paper_goal_holdable",
        "paper_goal_reach",
        "paper_goal_length",
    )
    summary = [{k: m[k] for k in keys} for m in maps]
    (out / "feasibility.json").write_text(json.dumps(summary, indent=2))
    print(f"{'gravity':<8} {'holdable':>9} {'torque-only':>12} {'horiz. reach m':>15} paper goal")
    for s in summary:
        print(
            f"{s['gravity']:<8} {100 * s['holdable_fraction']:>8.1f}% "
            f"{100 * s['holdable_fraction_torque_only']:>11.1f}% {s['horizontal_reach_min']:>15.2f} "
            f"{_yes_no(s['paper_goal_holdable'])}"
        )
    (out / "feasibility.md").write_text(render(summary))
    print(f"wrote {out / 'feasibility.png'}, feasibility.json, feasibility.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
