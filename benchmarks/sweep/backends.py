"""run_cells: every unfinished cell of a sweep, on local processes or on Ray (ray_backend)."""

from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from arm_mj.run.cli_support import one_line
from benchmarks.sweep import ray_backend
from benchmarks.sweep.cells import SweepResult, Tally, attempt, train_cell

BACKENDS = ("local", "ray")


def _run_local(tally: Tally, worker, jobs: int | None) -> None:
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(tally.pending)))
    if jobs == 1:
        for position in tally.pending:
            tally.running(1)
            tally.record(position, attempt(worker, tally.item(position)))
        return
    # spawn, and one cell per process (Python 3.11+): a fresh interpreter for each cell, nothing
    # inherited from this process's or another cell's MuJoCo or torch.
    fresh = {"max_tasks_per_child": 1} if sys.version_info >= (3, 11) else {}
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"), **fresh) as pool:
        futures = {pool.submit(attempt, worker, tally.item(p)): p for p in tally.pending}
        tally.running(jobs)
        left = len(futures)
        for future in as_completed(futures):
            try:
                outcome = future.result()
            except Exception as err:  # the process itself died (BrokenProcessPool): the pool stops every cell
                outcome = (False, f"{type(err).__name__}: {one_line(err)}; run the sweep again: each cell "
                                  f"resumes from its last checkpoint")
            left -= 1
            tally.record(futures[future], outcome)
            tally.running(min(jobs, left))


def run_cells(cells: list, directory: str | Path, jobs: int | None = None, worker=None, *, backend: str = "local",
              address: str | None = None, gpus_per_cell: float = 0.0, progress: bool = True) -> SweepResult:
    """Run every unfinished cell and return the finished ones' summaries and the failures.

    `backend` "local": `jobs` processes at a time (default: the core count; 1 runs in this
    process). "ray": each cell a Ray task of 1 CPU and `gpus_per_cell` GPUs, retried from its
    checkpoint when its worker dies; `address` a running cluster's (HOST:PORT, ray://HOST:PORT
    or auto), or None to start a Ray of `jobs` CPUs (default: the core count) for this call; a
    process already connected to Ray (ray.init) runs the cells there. A BackendError, before any
    cell runs, when Ray is not installed or not reachable.

    `worker((cell, directory))` runs one cell and returns its summary; the default trains an
    arm `Cell`. It must be a module-level function (workers are fresh processes). A cell needs
    a `name`: its directory under `directory`, where its files and any failure.txt go.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r}: use one of {', '.join(BACKENDS)}")
    # Absolute: a worker on another node, or in another working directory, writes to the same place.
    directory = Path(directory).resolve()
    worker = worker or train_cell
    if backend == "local":
        directory.mkdir(parents=True, exist_ok=True)
        tally = Tally(cells, directory, "local", progress)
        _run_local(tally, worker, jobs)
        return tally.result()
    with ray_backend.connect(address, jobs):  # first: a BackendError leaves nothing behind
        directory.mkdir(parents=True, exist_ok=True)
        tally = Tally(cells, directory, "ray", progress)
        ray_backend.run(tally, worker, jobs, gpus_per_cell)
    return tally.result()


