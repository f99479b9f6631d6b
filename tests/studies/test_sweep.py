"""Sweeps: local processes = in-process = Ray; results stream to JSONL; resume skips finished cells."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from studies.robustness import StudyConfig, run_cell
from studies.sweep import cell_key, read_results, run_sweep

CELLS = StudyConfig(
    policies=("pd_saturated",),
    grid={"delay": (1.0, 2.0), "push": (0.012,)},
    stress_grid={},
    combined=((("delay", 1.0), ("push", 0.012)),),
    goals=2,
).cells()


def _metrics(records: list[dict]) -> list[tuple]:
    return [
        (
            r["cell"]["perturbation"],
            r["cell"].get("level"),
            r["result"]["metrics"]["success_rate"],
            r["result"]["metrics"]["final_error_mean"],
            r["result"]["metrics"]["limit_violation_steps"],
        )
        for r in records
    ]


def test_processes_and_in_process_agree_and_stream_to_jsonl(tmp_path: Path) -> None:
    a = run_sweep(CELLS, run_cell, tmp_path / "a.jsonl", workers=2, progress=False)
    b = run_sweep(CELLS, run_cell, tmp_path / "b.jsonl", workers=1, progress=False)
    assert [r["key"] for r in a] == [cell_key(c) for c in CELLS]  # cell order, whatever the finish order
    assert _metrics(a) == _metrics(b)
    lines = (tmp_path / "a.jsonl").read_text().splitlines()
    assert len(lines) == len(CELLS) and {json.loads(x)["key"] for x in lines} == {r["key"] for r in a}


def test_resume_does_not_redo_finished_cells(tmp_path: Path) -> None:
    path = tmp_path / "cells.jsonl"
    first = run_sweep(CELLS[:2], run_cell, path, workers=1, progress=False)
    before = path.read_text()
    seen: list[str] = []
    allrec = run_sweep(
        CELLS, run_cell, path, workers=2, progress=False, on_result=lambda r: seen.append(r["key"])
    )
    assert sorted(seen) == sorted(cell_key(c) for c in CELLS[2:])  # only the new cells ran
    assert path.read_text().startswith(before)
    assert allrec[:2] == first
    again: list[str] = []
    run_sweep(CELLS, run_cell, path, workers=2, progress=False, on_result=lambda r: again.append(r["key"]))
    assert again == [] and len(path.read_text().splitlines()) == len(CELLS)


def test_a_torn_last_line_is_redone(tmp_path: Path) -> None:
    path = tmp_path / "cells.jsonl"
    run_sweep(CELLS, run_cell, path, workers=1, progress=False)
    text = path.read_text()
    last = text.splitlines()[-1]
    path.write_text(text[: len(text) - len(last) // 2 - 1])  # killed mid-write
    assert len(read_results(path)) == len(CELLS) - 1
    redo: list[str] = []
    run_sweep(CELLS, run_cell, path, workers=1, progress=False, on_result=lambda r: redo.append(r["key"]))
    assert redo == [json.loads(last)["key"]]
    assert len(read_results(path)) == len(CELLS) and all(json.loads(x) for x in path.read_text().splitlines())


def test_ray_local_instance_gives_the_same_results(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")  # the optional `cluster` extra; CI installs it through `all`
    try:
        local = run_sweep(CELLS[:2], run_cell, tmp_path / "local.jsonl", workers=1, progress=False)
        on_ray = run_sweep(
            CELLS[:2], run_cell, tmp_path / "ray.jsonl", workers=2, ray_address="local", progress=False
        )
    finally:
        ray.shutdown()
    assert _metrics(on_ray) == _metrics(local)


def test_bad_sweep_arguments_raise(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no cells"):
        run_sweep([], run_cell, tmp_path / "x.jsonl")
    with pytest.raises(ValueError, match="workers"):
        run_sweep(CELLS, run_cell, tmp_path / "x.jsonl", workers=0)
    assert not (tmp_path / "x.jsonl").exists()
