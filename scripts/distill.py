"""Distil SCP-MPC into a small MLP (behaviour cloning on MPC rollouts, then DAgger).

A thin front over :func:`studies.distill.distill`: writes ``<out>/model.pt`` (weights), ``config.json``
(settings, history, wall time) and ``history.csv`` (validation success and effort after BC and after
every DAgger round, written as the run goes), and prints the history table. Needs the ``rl`` extra
(torch): ``pip install -e ".[rl]"``.

Writes to ``out/distilled_mpc/`` (git-ignored) by default; ``--ship`` writes the shipped student's
folder ``policies/models/distilled_mpc/`` instead (tracked), ``--out DIR`` any folder.

Examples:
    python scripts/distill.py --ship                                        # the shipped student
    python scripts/distill.py --out /tmp/student --bc-episodes 3 --dagger-iterations 1 \\
        --dagger-episodes 2 --bc-epochs 5 --dagger-epochs 5 --val-episodes 2   # smoke
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from reachboom_gym import cli  # noqa: E402

OUT_DIR = Path("out/distilled_mpc")
SHIP_DIR = ROOT / "policies" / "models" / "distilled_mpc"


def build_parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring); imports torch (the ``rl`` extra)."""
    cli.require("torch", "distilling")
    from studies.distill import DistillConfig

    d = DistillConfig()
    p = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog=__doc__.split("\n\n", 2)[2].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("--out", type=Path, default=None, help=f"output folder (default {OUT_DIR})")
    where.add_argument(
        "--ship", action="store_true", help=f"write the shipped model's {SHIP_DIR.relative_to(ROOT)}/"
    )
    p.add_argument("--env-id", default=d.env_id)
    p.add_argument("--hidden", type=int, nargs="+", default=list(d.hidden))
    for name in (
        "bc_episodes",
        "dagger_iterations",
        "dagger_episodes",
        "bc_epochs",
        "dagger_epochs",
        "batch_size",
        "val_episodes",
        "seed",
    ):
        p.add_argument("--" + name.replace("_", "-"), type=int, default=getattr(d, name))
    p.add_argument("--beta0", type=float, default=d.beta0)
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--no-progress", action="store_true")
    return p


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Where this run writes: ``{"dir": ...}``."""
    return {"dir": args.out if args.out is not None else SHIP_DIR if args.ship else OUT_DIR}


@cli.main
def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    from policies.student import save_student
    from studies.distill import DistillConfig, config_dict, distill

    cfg = DistillConfig(
        env_id=a.env_id,
        hidden=tuple(a.hidden),
        bc_episodes=a.bc_episodes,
        dagger_iterations=a.dagger_iterations,
        dagger_episodes=a.dagger_episodes,
        beta0=a.beta0,
        bc_epochs=a.bc_epochs,
        dagger_epochs=a.dagger_epochs,
        batch_size=a.batch_size,
        lr=a.lr,
        val_episodes=a.val_episodes,
        seed=a.seed,
    )
    out = output_paths(a)["dir"]
    out.mkdir(parents=True, exist_ok=True)
    hist_path = out / "history.csv"
    hist_path.unlink(missing_ok=True)

    def log(row: dict[str, Any]) -> None:
        new = not hist_path.exists()
        with open(hist_path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)

    res = distill(cfg, progress=not a.no_progress, log=log)
    meta = {
        "name": "distilled_mpc",
        "kind": "torch",
        "model": "model.pt",
        "teacher": "MPCPolicy (SCP-MPC, policies.mpc) with default settings",
        "distill_config": config_dict(cfg),
        "history": res.history,
        "labels": res.n_labels,
        "teacher_steps": res.teacher_steps,
        "env_steps": res.teacher_steps,
        "train_wall_time_s": res.wall_time,
        "parameters": int(sum(p.numel() for p in res.student.parameters())),
    }
    save_student(res.student, out / "model.pt")
    (out / "config.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
    keys = ["stage", "labels", "val_success", "val_effort", "val_final_distance", "fit_loss", "wall_time_s"]
    print("  ".join(f"{k:>18}" for k in keys))
    for row in res.history:
        print("  ".join(f"{row[k]:>18.6g}" if isinstance(row[k], float) else f"{row[k]!s:>18}" for k in keys))
    print(f"saved {out / 'model.pt'} ({(out / 'model.pt').stat().st_size / 1024:.1f} kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
