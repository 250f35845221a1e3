"""The command-line options every sweep script shares, and what they do."""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from arm_mj.run.cli_support import positive_float, positive_int
from benchmarks.sweep import ray_backend
from benchmarks.sweep.backends import BACKENDS, run_cells
from benchmarks.sweep.cells import BackendError, SweepResult, finished_summary


def add_backend_arguments(parser: argparse.ArgumentParser, gpus: bool = True) -> None:
    """--backend, --address, --storage (and --gpus-per-cell, for cells that can train on a GPU)."""
    group = parser.add_argument_group("where the cells run")
    group.add_argument("--backend", choices=BACKENDS, default="local",
                       help="local: a process per cell on this machine (default); ray: a Ray task per cell, "
                            "retried from its checkpoint if its worker dies (pip install -e \".[ray]\")")
    group.add_argument("--address", default=None,
                       help="ray: a running cluster (HOST:PORT of its head, ray://HOST:PORT, or auto: the "
                            "cluster this node belongs to); absent: start a Ray on this machine for the run")
    group.add_argument("--storage", default=None,
                       help="directory the cells go into (default: the script's --out); on a cluster, a "
                            "filesystem every node mounts at the same path")
    if gpus:
        group.add_argument("--gpus-per-cell", type=positive_float, default=None,
                           help="ray: each cell asks for this many GPUs and trains on one (a fraction packs "
                                "several cells on a GPU); absent: each cell trains on the CPU")


def check_backend_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace, default: str | Path) -> Path:
    """Check the options add_backend_arguments added, as parser errors, and return where the
    cells go: --storage, else the script's --out, else `default`; args.storage is set to it."""
    out = getattr(args, "out", None)
    for flag, value in (("--out", out), ("--storage", args.storage)):
        if value is not None and not value.strip():
            parser.error(f"{flag} is empty (an unset shell variable?); give a directory")
    if args.storage is not None and out is not None and Path(args.storage) != Path(out):
        parser.error(f"--storage {args.storage} and --out {out} name two directories; give one of them")
    if args.backend == "local":
        for flag, value in (("--address", args.address), ("--gpus-per-cell", getattr(args, "gpus_per_cell", None))):
            if value is not None:
                parser.error(f"{flag} is for --backend ray; add --backend ray, or drop {flag}")
    else:
        try:
            ray_backend.check(args.address)
        except BackendError as err:
            parser.error(str(err))
    flag = "--storage" if args.storage is not None else "--out" if out is not None else "the default directory"
    args.storage = str(args.storage or out or default)
    problem = directory_problem(Path(args.storage))
    if problem is not None:
        parser.error(f"{flag} {args.storage}: {problem}")
    return Path(args.storage)


def check_unique(parser: argparse.ArgumentParser, args: argparse.Namespace, *flags: str) -> None:
    """A parser error for a value given twice to one of `flags` (list options): two cells of one
    name would train into one directory."""
    for flag in flags:
        values = getattr(args, flag.removeprefix("--").replace("-", "_"))
        twice = sorted({str(v) for v in values if values.count(v) > 1})
        if twice:
            parser.error(f"{flag} {' '.join(twice)} is given twice; give each value once")


def directory_problem(path: Path) -> str | None:
    """Why `path` cannot be a directory this process writes files into ('<what>; <fix>'), or None.

    Creates nothing: the nearest part of the path that exists must be a directory to write in."""
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not existing.is_dir():
        return f"{existing} is a file, not a directory; give a directory"
    try:
        tempfile.TemporaryFile(dir=existing).close()
    except OSError as err:
        return f"cannot write in {existing} ({err.strerror or err}); give a directory you can write to"
    return None


def run_cells_from_args(cells: list, args: argparse.Namespace, worker=None) -> SweepResult:
    """run_cells with the options add_backend_arguments added (and --jobs, where the script has it);
    check_backend_arguments must have checked them and set args.storage."""
    if args.storage is None:
        raise ValueError("args.storage is unset: call check_backend_arguments(parser, args, default) after parsing")
    return run_cells(cells, args.storage, getattr(args, "jobs", None), worker, backend=args.backend,
                     address=args.address, gpus_per_cell=getattr(args, "gpus_per_cell", None) or 0.0)


def add_sweep_arguments(parser: argparse.ArgumentParser, default_out: str) -> None:
    """What every table script takes: --seeds, --jobs, --out, --table-only and the back-end's options."""
    parser.add_argument("--seeds", type=positive_int, default=3, help="seeds per row (default 3)")
    parser.add_argument("--jobs", type=positive_int, default=None, help="cells at once (default: the core count)")
    parser.add_argument("--out", default=None, help=f"sweep directory (default {default_out})")
    parser.add_argument("--table-only", action="store_true",
                        help="train nothing: tabulate the finished cells and list the unfinished ones")
    add_backend_arguments(parser)


def finished_cells(cells: list, args: argparse.Namespace, parser: argparse.ArgumentParser):
    """(cells, summaries, failed): the finished cells and their summaries, read back with
    --table-only or else after running the unfinished ones on args' back-end, and a line
    naming the failed cells ('' if none). None, after saying why, when no cell has finished."""
    from arm_mj.run.loop import RunMismatchError

    out = Path(args.storage)
    try:
        if args.table_only:
            found = [(c, finished_summary(c, out)) for c in cells]
        else:
            result = run_cells_from_args(cells, args)
    except (BackendError, RunMismatchError) as err:
        parser.error(str(err))
    if args.table_only:
        missing = [c.name for c, summary in found if summary is None]
        if len(missing) == len(cells):
            print(f"no finished cells in {out}: run without --table-only first")
            return None
        if missing:
            print(f"{len(missing)} of {len(cells)} cells not finished, left out: {', '.join(missing)}\n")
        done = [(c, summary) for c, summary in found if summary is not None]
        return [c for c, _ in done], [summary for _, summary in done], ""
    if not result.cells:
        print(f"no cell finished: {result.failure_line()}")
        return None
    failed = f"{result.failure_line()}; left out of the table, run again once fixed\n" if result.failures else ""
    return result.cells, result.summaries, failed


def report_end(cells: list, failed: str, started: float, wrote: str) -> int:
    """The table scripts' last lines: the failed cells, the time, what was written; the exit status."""
    if failed:
        print(f"\n{failed}", end="")
    print(f"\n{len(cells)} cells in {(time.perf_counter() - started) / 60:.1f} min (cells already finished are "
          f"read back); wrote {wrote}")
    return 1 if failed else 0


