"""Run a set of training cells in parallel processes, resumably, and aggregate them.

A cell is one training run (arm, mode, seed, budget, agent overrides) in its own
directory under the sweep directory. Finished cells (summary.json present) are
never run again; a cell with a checkpoint but no summary resumes from it.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
from pathlib import Path

import numpy as np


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
    """apply the plain command's per-mode agent defaults under `agent` (False: DDPGConfig's own)"""
    num_envs: int | None = None
    """arms stepped together (None: the plain command's default)"""

    @property
    def row(self) -> str:
        return self.label or f"{self.model} {self.mode}"

    @property
    def name(self) -> str:
        return f"{self.row.replace(' ', '-')}-s{self.seed}"

    def agent_config(self):
        from agents import DDPGConfig
        from arm_mj.run.config import default_agent_config

        overrides = dict(self.agent)
        return default_agent_config(self.mode, **overrides) if self.mode_defaults else DDPGConfig(**overrides)


def finished_summary(cell: Cell, directory: str | Path) -> dict | None:
    """The summary of a finished cell (its summary.json), None while it is unfinished."""
    path = Path(directory) / cell.name / "summary.json"
    return json.loads(path.read_text()) if path.is_file() else None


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
    extra = {} if cell.num_envs is None else {"num_envs": cell.num_envs}
    cfg = TrainConfig(model=cell.model, mode=cell.mode, goal_mode=cell.goal_mode, seed=cell.seed,
                      total_steps=cell.total_steps, out=str(out), eval_episodes=cell.eval_episodes, **extra)
    return train(cfg, cell.agent_config(), resume=(out / "checkpoint.pt").exists(), progress=False)


def run_cells(cells: list, directory: str | Path, jobs: int | None = None, worker=None) -> list[dict]:
    """Run every unfinished cell, `jobs` at a time (default: the core count).

    `worker((cell, directory))` runs one cell and returns its summary; the default
    trains an arm `Cell`. It must be a module-level function (workers are spawned).
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    worker = worker or _run_cell
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(cells)))
    work = [(cell, str(directory)) for cell in cells]
    if jobs == 1:
        return [worker(w) for w in work]
    # spawn: a fresh interpreter per worker, nothing inherited from this process's MuJoCo or torch.
    with multiprocessing.get_context("spawn").Pool(jobs, maxtasksperchild=1) as pool:
        return list(pool.imap(worker, work))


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
