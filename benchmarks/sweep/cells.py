"""A cell, one training run of a sweep in its own directory, and the account of running cells.

Finished cells (summary.json present) are never run again, whichever back-end ran them; a
cell with a checkpoint but no summary resumes from it. A cell that fails is reported with a
one-line cause and its traceback in its directory's failure.txt, and the others go on.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import traceback
from pathlib import Path
from typing import Any

from arm_mj.run.cli_support import one_line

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
        from arm_mj.run.config import default_agent_config

        return default_agent_config(**dict(self.agent))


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


def set_aside_unstarted(out: Path) -> None:
    """A cell directory holding run files but no checkpoint (killed before its first one) has nothing
    to resume: it is renamed to OUT.unstarted-N, kept, and the cell starts afresh."""
    from arm_mj.run.rundir import run_files

    out = Path(out)
    if not out.is_dir() or (out / "checkpoint.pt").exists() or not run_files(out):
        return
    n = 1
    while out.with_name(f"{out.name}.unstarted-{n}").exists():
        n += 1
    out.rename(out.with_name(f"{out.name}.unstarted-{n}"))


def train_cell(args) -> dict:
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
    set_aside_unstarted(out)
    return train(cfg, cell.agent_config(), resume=(out / "checkpoint.pt").exists(), progress=False)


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


def attempt(worker, item) -> tuple[bool, Any]:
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


