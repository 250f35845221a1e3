"""Run a set of training cells, resumably, on local processes or on a Ray cluster, and aggregate them.

A cell is one training run (arm, mode, seed, budget, agent overrides) in its own
directory under the sweep directory. Finished cells (summary.json present) are
never run again, whichever back-end ran them; a cell with a checkpoint but no
summary resumes from it. A cell that fails is reported and the others go on.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from arm_mj.run.cli_support import one_line, positive_float

BACKENDS = ("local", "ray")
FAILURE_FILE = "failure.txt"
"""the traceback of a cell's last failure, in its directory (removed when the cell finishes)"""


@dataclasses.dataclass(frozen=True)
class Cell:
    model: str
    mode: str
    seed: int
    total_steps: int | None = None
    goal_mode: str = "random"
    label: str = ""
    """row name in the table; empty: '<model> <mode>'"""
    agent: tuple = ()
    """DDPGConfig overrides as (name, value) pairs"""
    eval_episodes: int = 100
    mode_defaults: bool = True
    """apply the plain command's agent defaults (default_agent_config) under `agent` (False: DDPGConfig's own)"""
    num_envs: int | None = None
    """arms stepped together (None: the plain command's default)"""
    checkpoint_every: int | None = None
    """environment steps between checkpoints, the most a killed cell loses (None: the plain command's default)"""

    @property
    def row(self) -> str:
        return self.label or f"{self.model} {self.mode}"

    @property
    def name(self) -> str:
        return f"{self.row.replace(' ', '-')}-s{self.seed}"

    def budget(self) -> int:
        """The steps this cell trains for: its own total_steps, else the plain command's budget."""
        from arm_mj.run.config import TrainConfig

        return TrainConfig(model=self.model, mode=self.mode, total_steps=self.total_steps).resolved().total_steps

    def agent_config(self):
        from agents import DDPGConfig
        from arm_mj.run.config import default_agent_config

        overrides = dict(self.agent)
        return default_agent_config(self.mode, self.model, **overrides) if self.mode_defaults else DDPGConfig(**overrides)


def finished_summary(cell: Cell, directory: str | Path) -> dict | None:
    """The summary of a finished cell (its summary.json), None while it is unfinished.

    A cell trained under other agent settings (the defaults changed since, or another
    command wrote the directory) raises RunMismatchError rather than enter the table, as
    resuming a killed one does, and so does one trained for more steps than the cell's
    budget. One trained for fewer (the default budget grew since) is unfinished: the sweep
    resumes it to the budget, which trains what a fresh run would (the actor's rate decays
    by updates, not by the budget); its evaluations up to the old budget keep their spacing."""
    from agents import DDPGConfig
    from arm_mj.run.loop import RunMismatchError, config_changes

    run = Path(directory) / cell.name
    path = run / "summary.json"
    if not path.is_file():
        return None
    wanted = cell.agent_config().to_dict()
    stored = None
    if (run / "config.json").is_file():
        try:
            stored = json.loads((run / "config.json").read_text())["agent"]
        except (ValueError, KeyError, TypeError):
            raise RunMismatchError(f"{run / 'config.json'} is not a run's config (unreadable, or no agent settings): "
                                   f"remove {run} to retrain it.") from None
    changed = config_changes(stored, wanted)
    if changed:
        stored = DDPGConfig.as_written(stored)  # as config_changes reads it
        differ = ", ".join(f"{k} {stored.get(k)!r} (wanted {wanted.get(k)!r})" for k in changed)
        raise RunMismatchError(f"{run} was trained with other agent settings than this table's: {differ}. "
                               f"Give the table a new --out, or remove {run} to retrain it.")
    summary = json.loads(path.read_text())
    # The budget the run was asked for: its steps overshoot it up to the next whole batched step.
    trained = summary.get("config", {}).get("train", {}).get("total_steps", summary.get("total_steps"))
    wanted_steps = cell.budget()
    if trained is not None and trained < wanted_steps:
        return None  # a shorter budget than the table's (the defaults grew since): unfinished, resumed to it
    if trained is not None and trained > wanted_steps:
        raise RunMismatchError(f"{run} was trained for {trained:,} steps, more than the {wanted_steps:,} this table "
                               f"asks for. Give the table a new --out, or remove {run} to retrain it.")
    return summary


def _run_cell(args) -> dict:
    cell, directory = args
    import torch

    # One core per cell: cells run side by side, up to the core count.
    torch.set_num_threads(1)
    from arm_mj.run.config import TrainConfig
    from arm_mj.run.training import train

    done = finished_summary(cell, directory)
    if done is not None:
        return done
    out = Path(directory) / cell.name
    extra = {name: getattr(cell, name) for name in ("num_envs", "checkpoint_every") if getattr(cell, name) is not None}
    cfg = TrainConfig(model=cell.model, mode=cell.mode, goal_mode=cell.goal_mode, seed=cell.seed,
                      total_steps=cell.total_steps, out=str(out), eval_episodes=cell.eval_episodes, **extra)
    return train(cfg, cell.agent_config(), resume=(out / "checkpoint.pt").exists(), progress=False)


# --- running the cells --------------------------------------------------------------------------------


class BackendError(RuntimeError):
    """The Ray back-end missing or not reachable, before any cell runs: the message says what to do."""


@dataclasses.dataclass
class SweepResult:
    """What a sweep gives back, the same from either back-end."""

    cells: list
    """the cells that finished, now or in an earlier run, in the order they were given"""
    summaries: list[dict]
    """their summaries, one per cell of `cells`"""
    failures: list[tuple[Any, str]]
    """(cell, one-line cause) for each cell that failed; the traceback is in its directory's failure.txt"""

    def failure_line(self) -> str | None:
        """One line naming each failed cell and its cause, for a script's last word; None when none failed."""
        if not self.failures:
            return None
        total = len(self.cells) + len(self.failures)
        causes = "; ".join(f"{cell.name}: {cause}" for cell, cause in self.failures)
        return f"{len(self.failures)} of {total} cells failed: {causes}"


def _attempt(worker, item) -> tuple[bool, Any]:
    """(True, summary) or (False, one-line cause): an error in a cell is reported, not raised,
    so that it never stops the other cells. Runs where the cell runs, so the traceback is
    written beside the cell's files."""
    cell, directory = item
    failure = Path(directory) / cell.name / FAILURE_FILE
    try:
        summary = worker(item)
    except Exception as err:
        try:
            failure.parent.mkdir(parents=True, exist_ok=True)
            failure.write_text(traceback.format_exc())
        except OSError:
            pass  # the cause still travels back; only the traceback is lost
        return False, f"{type(err).__name__}: {one_line(err)}"
    failure.unlink(missing_ok=True)
    return True, summary


class Tally:
    """The driver's account of a sweep: each cell's outcome, and one tqdm line of cells
    done / running / failed with an ETA; each failure's cause on a line of its own.

    Finished cells are read back here rather than sent to a worker, so a resumed sweep
    starts no process for them and the ETA counts only the cells still to run."""

    def __init__(self, cells: list, directory: Path, desc: str, progress: bool):
        from tqdm import tqdm

        self.cells, self.directory = list(cells), directory
        self.outcomes: dict[int, tuple[bool, Any]] = {}
        for position, cell in enumerate(self.cells):
            done = finished_summary(cell, directory) if isinstance(cell, Cell) else None
            if done is not None:
                self.outcomes[position] = (True, done)
        self.pending = [p for p in range(len(self.cells)) if p not in self.outcomes]
        self.failed = 0
        self._running = 0
        self._bar = tqdm(total=len(self.cells), initial=len(self.outcomes), desc=desc, unit="cell",
                         disable=not progress, file=sys.stderr, dynamic_ncols=True)
        self.running(0)

    def item(self, position: int) -> tuple[Any, str]:
        """What a worker is given: the cell and the directory the cells go into."""
        return self.cells[position], str(self.directory)

    def running(self, count: int) -> None:
        self._running = count
        self._bar.set_postfix_str(f"running {count}, failed {self.failed}")

    def record(self, position: int, outcome: tuple[bool, Any]) -> None:
        self.outcomes[position] = outcome
        ok, payload = outcome
        if not ok:
            self.failed += 1
            self._bar.write(f"failed: {self.cells[position].name}: {payload}", file=sys.stderr)
        self._bar.update(1)
        self.running(self._running)  # the failed count

    def result(self) -> SweepResult:
        self._bar.close()
        done = [(self.cells[p], payload) for p, (ok, payload) in sorted(self.outcomes.items()) if ok]
        return SweepResult([c for c, _ in done], [s for _, s in done],
                           [(self.cells[p], payload) for p, (ok, payload) in sorted(self.outcomes.items()) if not ok])


def _run_local(tally: Tally, worker, jobs: int | None) -> None:
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(tally.pending)))
    if jobs == 1:
        for position in tally.pending:
            tally.running(1)
            tally.record(position, _attempt(worker, tally.item(position)))
        return
    # spawn, and one cell per process (Python 3.11+): a fresh interpreter for each cell, nothing
    # inherited from this process's or another cell's MuJoCo or torch.
    fresh = {"max_tasks_per_child": 1} if sys.version_info >= (3, 11) else {}
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"), **fresh) as pool:
        futures = {pool.submit(_attempt, worker, tally.item(p)): p for p in tally.pending}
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
    worker = worker or _run_cell
    if backend == "local":
        directory.mkdir(parents=True, exist_ok=True)
        tally = Tally(cells, directory, "local", progress)
        _run_local(tally, worker, jobs)
        return tally.result()
    from benchmarks import sweep_ray

    with sweep_ray.connect(address, jobs):  # first: a BackendError leaves nothing behind
        directory.mkdir(parents=True, exist_ok=True)
        tally = Tally(cells, directory, "ray", progress)
        sweep_ray.run(tally, worker, jobs, gpus_per_cell)
    return tally.result()


# --- the scripts' options -----------------------------------------------------------------------------


def add_backend_arguments(parser: argparse.ArgumentParser, gpus: bool = True) -> None:
    """--backend, --address, --storage (and --gpus-per-cell, for cells that can train on a GPU)."""
    group = parser.add_argument_group("where the cells run (benchmarks.sweep)")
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
    if args.storage is not None and out is not None and Path(args.storage) != Path(out):
        parser.error(f"--storage {args.storage} and --out {out} name two directories; give one of them")
    if args.backend == "local":
        for flag, value in (("--address", args.address), ("--gpus-per-cell", getattr(args, "gpus_per_cell", None))):
            if value is not None:
                parser.error(f"{flag} is for --backend ray; add --backend ray, or drop {flag}")
    else:
        from benchmarks import sweep_ray

        try:
            sweep_ray.check(args.address)
        except BackendError as err:
            parser.error(str(err))
    args.storage = str(args.storage or out or default)
    return Path(args.storage)


def run_cells_from_args(cells: list, args: argparse.Namespace, worker=None) -> SweepResult:
    """run_cells with the options add_backend_arguments added (and --jobs, where the script has it);
    check_backend_arguments must have checked them and set args.storage."""
    if args.storage is None:
        raise ValueError("args.storage is unset: call check_backend_arguments(parser, args, default) after parsing")
    return run_cells(cells, args.storage, getattr(args, "jobs", None), worker, backend=args.backend,
                     address=args.address, gpus_per_cell=getattr(args, "gpus_per_cell", None) or 0.0)


def add_sweep_arguments(parser: argparse.ArgumentParser, default_out: str) -> None:
    """What every table script takes: --seeds, --jobs, --out, --table-only and the back-end's options."""
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=None, help="cells at once (default: the core count)")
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


# --- the table ----------------------------------------------------------------------------------------


def iqm_interval(values, confidence: float = 0.95, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """The interquartile mean over seeds and rliable's stratified bootstrap interval of it
    (Agarwal et al. 2021), as (iqm, low, high).

    The IQM is the mean of the middle half, a quarter cut from each end (scipy's trim_mean:
    with fewer than 4 seeds nothing is cut and it is the mean). The bootstrap is seeded, so a
    table comes out the same each time it is made."""
    import warnings

    try:
        from rliable import library, metrics
    except ImportError:
        raise ImportError('the table\'s intervals need rliable: pip install -e ".[bench]", then run the same '
                          'command again (finished cells are read back)') from None

    scores = {"row": np.asarray(values, dtype=float).reshape(-1, 1)}  # runs x tasks, one task
    # rliable's StratifiedBootstrap (1.2.0) draws its resamples with the global np.random.choice,
    # whatever random_state it is given: the global generator is seeded for the call, then put back.
    caller_state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            # arch, under rliable, deprecates the random_state= that rliable passes it.
            warnings.simplefilter("ignore", FutureWarning)
            point, interval = library.get_interval_estimates(
                scores, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps,
                confidence_interval_size=confidence, random_state=np.random.RandomState(seed))
    finally:
        np.random.set_state(caller_state)
    return float(point["row"][0]), float(interval["row"][0, 0]), float(interval["row"][1, 0])


def _censored_median(steps: list) -> float | None:
    """Median over seeds of the steps to a level, a seed that never got there counting as
    beyond the budget: defined while more than half the seeds got there, else None."""
    median = float(np.median([np.inf if t is None else t for t in steps]))
    return None if np.isinf(median) else median


def aggregate(cells: list[Cell], summaries: list[dict]) -> list[dict]:
    """One row per table row: the held-out success's IQM over seeds with its interval (and its
    mean), and the rest."""
    rows: dict[str, list[tuple[Cell, dict]]] = {}
    for cell, summary in zip(cells, summaries):
        rows.setdefault(cell.row, []).append((cell, summary))
    table = []
    for row, members in rows.items():
        finals = [s["final_eval"] for _, s in members]
        success = [f["success_rate"] for f in finals]
        iqm, low, high = iqm_interval(success)
        steps = [f["median_steps_to_success"] for f in finals if f.get("median_steps_to_success") is not None]
        to_80 = [s["steps_to_80pct_success"] for _, s in members]
        table.append({
            "row": row,
            "seeds": len(members),
            "budget": members[0][1]["total_steps"],
            "success_iqm": iqm,
            "success_iqm_low": low,
            "success_iqm_high": high,
            "success_mean": float(np.mean(success)),
            "median_steps_to_success": float(np.median(steps)) if steps else None,
            "final_distance_m": float(np.mean([f["mean_final_distance"] for f in finals])),
            "steps_to_80pct": _censored_median(to_80),
            "reached_80pct": f"{sum(t is not None for t in to_80)}/{len(to_80)}",
            "wall_time_s": float(np.mean([s["wall_time_s"] for _, s in members])),
        })
    return table


def markdown(table: list[dict]) -> str:
    lines = [
        "| cell | seeds | budget (steps) | held-out success, IQM [95% CI: rliable's stratified bootstrap] | "
        "median steps to success | final distance (cm) | steps to 80% (median over seeds; seeds that got there) | "
        "wall time per run (min) |",
        "|---|---:|---:|---|---:|---:|---|---:|",
    ]
    for r in table:
        steps = "–" if r["median_steps_to_success"] is None else f"{r['median_steps_to_success']:.0f}"
        to_80 = "–" if r["steps_to_80pct"] is None else f"{r['steps_to_80pct']:,.0f}"
        lines.append(
            f"| {r['row']} | {r['seeds']} | {r['budget']:,} | {100 * r['success_iqm']:.0f}% "
            f"[{100 * r['success_iqm_low']:.0f}, {100 * r['success_iqm_high']:.0f}] | {steps} | "
            f"{100 * r['final_distance_m']:.1f} | {to_80} ({r['reached_80pct']}) | {r['wall_time_s'] / 60:.1f} |"
        )
    return "\n".join(lines)


def write_table(cells: list[Cell], summaries: list[dict], directory: Path, extra: str = "") -> tuple[list[dict], str, int]:
    """Aggregate the cells and write table.md (the table, then `extra`), table.csv and a
    learning curve per row into `directory`; returns the rows, the markdown and the curve count."""
    table = aggregate(cells, summaries)
    text = markdown(table)
    (directory / "table.md").write_text(text + (f"\n\n{extra}" if extra else "") + "\n")
    write_csv(table, directory / "table.csv")
    return table, text, len(plot_curves(cells, directory))


def report_end(cells: list, failed: str, started: float, wrote: str) -> int:
    """The table scripts' last lines: the failed cells, the time, what was written; the exit status."""
    if failed:
        print(f"\n{failed}", end="")
    print(f"\n{len(cells)} cells in {(time.perf_counter() - started) / 60:.1f} min (cells already finished are "
          f"read back); wrote {wrote}")
    return 1 if failed else 0


def write_csv(table: list[dict], path: Path) -> None:
    import csv

    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, list(table[0]))
        writer.writeheader()
        writer.writerows(table)


def plot_curves(cells: list[Cell], directory: Path) -> list[Path]:
    """One PNG per row: held-out success against steps, a line per seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from arm_mj.run.plots import read_eval_curve, success_panel

    by_row: dict[str, list[Cell]] = {}
    for cell in cells:
        by_row.setdefault(cell.row, []).append(cell)
    written = []
    for row, members in by_row.items():
        fig, ax = plt.subplots(figsize=(6, 3.2))
        for cell in members:
            curve = read_eval_curve(directory / cell.name / "eval.csv")
            if curve is not None:
                ax.plot(*curve, marker="o", ms=3, label=f"seed {cell.seed}")
        success_panel(ax, row)
        if ax.lines:  # cells without an eval.csv draw nothing
            ax.legend(loc="lower right")
        fig.tight_layout()
        written.append(directory / f"curve_{row.replace(' ', '_')}.png")
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)
    return written
