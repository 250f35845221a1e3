"""A sweep's table: the held-out success over seeds as an IQM with its interval, and the curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmarks.sweep.cells import Cell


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
    # rliable's StratifiedBootstrap (rliable 1.2) draws its resamples with the global np.random.choice,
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
