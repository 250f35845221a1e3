"""PNG plots of a run: the course report's Figure 5 and the held-out success rate."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def _read(path: Path) -> dict[str, np.ndarray]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) if r[k] not in ("", "None") else np.nan for r in rows]) for k in rows[0]}


def _rolling(values: np.ndarray, window: int) -> np.ndarray:
    if len(values) < window:
        return values
    kernel = np.ones(window) / window
    return np.convolve(values, kernel, mode="valid")


def success_panel(ax, title: str) -> None:
    """The axes of a held-out success curve: percent against environment steps."""
    ax.set_ylim(-2, 102)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("held-out success (%)")
    ax.grid(alpha=0.3)
    ax.set_title(title)


def read_eval_curve(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps, success in %) of an eval.csv, None when there is none."""
    if not path.exists():
        return None
    evals = _read(path)
    return (evals["step"], 100 * evals["success_rate"]) if evals else None


def _save(fig, path: Path) -> Path:
    """Write a figure as PNG atomically (a kill leaves the old figure or the new one) and close it."""
    import matplotlib.pyplot as plt

    from arm_mj.run.rundir import write_atomically

    try:
        return write_atomically(path, lambda f: fig.savefig(f, format="png", dpi=110))
    finally:
        plt.close(fig)


def plot_run(run_dir: str | Path) -> list[Path]:
    """Write figure5.png (steps and reward per step, per episode) and eval_success.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    written = []
    episodes = _read(run_dir / "episodes.csv")
    if episodes:
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        window = max(1, len(episodes["episode"]) // 50)
        for ax, key, label in ((axes[0], "length", "steps per episode"), (axes[1], "reward_per_step", "reward per step")):
            ax.plot(episodes["episode"], episodes[key], color="0.75", lw=0.6)
            smooth = _rolling(episodes[key], window)
            ax.plot(episodes["episode"][window - 1 :], smooth, color="C0", lw=1.5, label=f"mean of {window}")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            ax.legend(loc="best")
        axes[1].set_xlabel("episode")
        fig.suptitle(f"{run_dir.name}: training episodes (course report, Figure 5)")
        fig.tight_layout()
        written.append(_save(fig, run_dir / "figure5.png"))
    curve = read_eval_curve(run_dir / "eval.csv")
    if curve is not None:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(*curve, marker="o", color="C2")
        success_panel(ax, f"{run_dir.name}: held-out evaluation, greedy policy")
        fig.tight_layout()
        written.append(_save(fig, run_dir / "eval_success.png"))
    return written
