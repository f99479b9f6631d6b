"""Sweeps that scale out: run a worker over a list of cells, locally in processes or on a Ray cluster.

>>> results = run_sweep(cells, my_worker, "out/cells.jsonl")                      # doctest: +SKIP
>>> results = run_sweep(cells, my_worker, "out/cells.jsonl", ray_address="auto")  # doctest: +SKIP

A *cell* is a JSON-able dict (e.g. ``{"policy": "mpc", "perturbation": "delay", "level": 2}``); its
key is its canonical JSON (sorted keys). The worker is a module-level function ``f(cell) -> dict``
(importable by name, so processes and Ray workers can run it). Each result is appended to a JSONL file
the moment it arrives, as ``{"key": ..., "cell": ..., "result": ...}``, flushed and fsynced, so an
interrupted sweep (Ctrl-C, a killed job, a lost node) resumes by running the same call again: cells
whose key is already in the file are not redone, and a torn last line is ignored (and rewritten).

Backends (the same call, the same results):

- ``workers=1``: in this process (no pickling; handy for debugging);
- default: a ``multiprocessing`` pool of ``workers`` processes (the CPU count), terminated on interrupt;
- ``ray_address``: ``"local"`` starts a private Ray instance with ``workers`` CPUs; ``"auto"`` or
  ``"HOST:PORT"`` joins a running cluster (``ray`` is the optional ``cluster`` extra). On a remote
  cluster the ``policies`` and ``reachboom_gym`` packages are shipped with the job (``py_modules``).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from policies.evaluation import json_default

Cell = Mapping[str, Any]
Worker = Callable[[Cell], dict[str, Any]]


def cell_key(cell: Cell) -> str:
    """The canonical key of a cell: its JSON with sorted keys."""
    return json.dumps(dict(cell), sort_keys=True, separators=(",", ":"), default=str)


def read_results(path: str | Path) -> dict[str, dict[str, Any]]:
    """Finished cells in a results file: key -> record (``cell``, ``result``, ...). Torn lines are skipped."""
    p = Path(path)
    out: dict[str, dict[str, Any]] = {}
    if not p.exists():
        return out
    with open(p, encoding="utf-8") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line torn by an interruption; the cell is redone
            if isinstance(rec, dict) and "key" in rec and "result" in rec:
                out[str(rec["key"])] = rec
    return out


def _repair(path: Path) -> None:
    """Drop a torn (unterminated) last line so appends start on a fresh line."""
    if not path.exists() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if data.endswith(b"\n"):
        return
    cut = data.rfind(b"\n") + 1
    with open(path, "r+b") as fh:
        fh.truncate(cut)


class _Writer:
    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        _repair(path)
        self.fh = open(path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def write(self, key: str, cell: Cell, result: dict[str, Any], elapsed: float) -> dict[str, Any]:
        rec = {
            "key": key,
            "cell": dict(cell),
            "result": result,
            "elapsed_s": elapsed,
            "finished": time.time(),
        }
        line = json.dumps(rec, default=json_default)
        self.fh.write(line + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())
        out: dict[str, Any] = json.loads(line)
        return out

    def close(self) -> None:
        self.fh.close()


def _timed(worker: Worker, cell: Cell) -> tuple[dict[str, Any], float]:
    t0 = time.perf_counter()
    res = worker(cell)
    return res, time.perf_counter() - t0


def _call(job: tuple[Worker, str, Cell]) -> tuple[str, dict[str, Any], float]:
    worker, key, cell = job
    res, el = _timed(worker, cell)
    return key, res, el


def _run_local(
    worker: Worker, pending: list[tuple[str, Cell]], workers: int
) -> Iterator[tuple[str, Any, float]]:
    if workers == 1:
        for key, cell in pending:
            yield _call((worker, key, cell))
        return
    import multiprocessing as mp

    pool = mp.get_context().Pool(min(workers, len(pending)))
    try:
        yield from pool.imap_unordered(_call, [(worker, k, c) for k, c in pending], chunksize=1)
        pool.close()
    finally:
        pool.terminate()  # an interrupted sweep stops its workers at once (finished cells are on disk)
        pool.join()


def _ray_init(address: str, workers: int) -> Any:
    try:
        import ray
    except ImportError:
        raise ValueError("ray_address needs Ray: pip install 'reachboom-gym[cluster]'") from None
    if ray.is_initialized():
        return ray
    if address == "local":
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    else:
        import policies
        import reachboom_gym

        ray.init(
            address=address,
            runtime_env={"py_modules": [policies, reachboom_gym]},
            log_to_driver=False,
        )
    return ray


def _run_ray(
    worker: Worker, pending: list[tuple[str, Cell]], address: str, workers: int
) -> Iterator[tuple[str, Any, float]]:
    ray = _ray_init(address, workers)
    remote = ray.remote(num_cpus=1)(_timed)
    refs = {remote.remote(worker, dict(cell)): key for key, cell in pending}
    left = list(refs)
    try:
        while left:
            done, left = ray.wait(left, num_returns=1)
            for r in done:
                res, el = ray.get(r)
                yield refs[r], res, el
    finally:
        for r in left:
            ray.cancel(r, force=True)


def run_sweep(
    cells: Sequence[Cell],
    worker: Worker,
    results_path: str | Path,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    desc: str = "sweep",
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``worker`` on every cell not yet in ``results_path``; return all records in cell order.

    Args:
        cells: JSON-able dicts (duplicates run once).
        worker: module-level function ``f(cell) -> dict`` (JSON-able result).
        results_path: JSONL file (appended; read first to skip finished cells).
        workers: processes / Ray CPUs (None: ``os.cpu_count()``; 1: in this process).
        ray_address: None (local processes), ``"local"``, ``"auto"`` or ``"HOST:PORT"``.
        progress: show a tqdm bar (finished cells count from the start).
        desc: the bar's label.
        on_result: called with each new record as it is written.

    Returns:
        One record per distinct cell: ``{"key", "cell", "result", "elapsed_s", "finished"}``.

    Raises:
        ValueError: no cells, bad ``workers``, or Ray asked for but not installed.
    """
    if not cells:
        raise ValueError("the sweep has no cells")
    n = (os.cpu_count() or 1) if workers is None else workers
    if int(n) != n or n < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    path = Path(results_path)
    keyed: dict[str, Cell] = {}
    for c in cells:
        keyed.setdefault(cell_key(c), c)
    done = read_results(path)
    pending = [(k, c) for k, c in keyed.items() if k not in done]
    from tqdm.auto import tqdm

    bar = tqdm(
        total=len(keyed), initial=len(keyed) - len(pending), disable=not progress, desc=desc, unit="cell"
    )
    writer = _Writer(path)
    try:
        if pending:
            stream = (
                _run_ray(worker, pending, ray_address, int(n))
                if ray_address is not None
                else _run_local(worker, pending, int(n))
            )
            for key, res, el in stream:
                rec = writer.write(key, keyed[key], res, el)
                done[key] = rec
                if on_result is not None:
                    on_result(rec)
                bar.update(1)
    finally:
        writer.close()
        bar.close()
    return [done[k] for k in keyed]
