"""Robustness-study benchmark: wall time of the study grid (the issue's target: the full default grid,
>= 5 policies x >= 6 perturbations x 3 levels x >= 20 goals, in <= 20 minutes on 2 cores).

``small``: one tiny grid (MPC and saturated PD, two perturbations at one level and the two combined,
2 goals). ``full``: the whole default grid of :class:`studies.robustness.StudyConfig`, local processes
on every core, from scratch. Rows: the wall time, the episodes per second, and per SCP-MPC variant the
envelope and the combined cells meeting the target (:func:`studies.robustness.meets_target`).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from studies.benchmarks import Row, row


def run(budget: str) -> list[Row]:
    from studies.robustness import StudyConfig, meets_target, run_study

    if budget == "small":
        cfg = StudyConfig(
            policies=("mpc", "pd_saturated"),
            grid={"delay": (1.0,), "push": (0.012,)},
            stress_grid={},
            combined=((("delay", 1.0), ("push", 0.012)),),
            goals=2,
        )
        target, limit = "", None
    else:
        cfg = StudyConfig()
        target, limit = "<= 1200 s", 1200.0
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        study = run_study(cfg, Path(d) / "cells.jsonl", workers=cores, progress=budget != "small")
        wall = time.perf_counter() - t0
    episodes = sum(int(r["episodes"]) for r in study.rows)
    label = (
        f"study {len(cfg.policies)} policies x {len(cfg.grid)} perturbations x levels x {cfg.goals} goals "
        f"({len(study.rows)} cells)"
    )
    rows = [
        row("robustness", label, wall, "s", target, None if limit is None else wall <= limit, cores=cores),
        row("robustness", "episodes per second", episodes / wall, "1/s"),
    ]
    full = limit is not None
    for pol in (p for p in cfg.policies if p.startswith("mpc")):
        for grid, what in (("default", "envelope"), ("combined", "combined")):
            cells = [r for r in study.rows if r["policy"] == pol and r["grid"] == grid]
            ok = sum(1 for r in cells if meets_target(r))
            rows.append(
                row(
                    "robustness",
                    f"{pol}: {what} cells with >= 95 % success and zero violations of any kind",
                    float(ok),
                    f"of {len(cells)}",
                    f"{len(cells)} of {len(cells)}" if full else "",
                    (ok == len(cells)) if full else None,
                )
            )
    return rows
