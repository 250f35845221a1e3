"""A bridge to published scores: our DDPG, unchanged, on dm_control's reacher.

    python -m benchmarks.dmc_bridge [--tasks easy hard] [--seeds 3] [--checkpoints 100000 250000 500000] [--jobs 2]
    python -m benchmarks.dmc_bridge --quick           # minutes: 10k steps, 1 seed, return at 5k and 10k
    python -m benchmarks.dmc_bridge --gamma 0.99      # a diagnostic beside the bridge: one field changed

Reports the mean episode return (10 greedy episodes, 1000 steps each) at each
checkpoint, against the published DDPG figures at 500k steps, mean of 10
seeds (danijar/dreamerv3 score files): 964 +- 12 (easy), 974 +- 16 (hard).

Each (task, seed) run has its own directory under --out, runs side by side up
to --jobs, and writes returns.json after every checkpoint. A killed run resumes
from its last checkpoint.pt (saved at episode ends every --save-every steps),
and the table is printed from whatever returns are on disk, so a sweep of
several hours can be spread over sessions.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

PUBLISHED_500K = {"easy": (964, 12), "hard": (974, 16)}


class DmControlEnv(gym.Env):
    """A dm_control suite task as a Gymnasium env: flat observations, the spec's
    action bounds, the suite's time limit as truncation (its discount is never 0)."""

    metadata = {"render_modes": []}

    def __init__(self, domain: str, task: str, seed: int = 0):
        from dm_control import suite

        self._env = suite.load(domain, task, task_kwargs={"random": seed})
        spec = self._env.action_spec()
        self.action_space = spaces.Box(spec.minimum.astype(np.float32), spec.maximum.astype(np.float32))
        size = sum(int(np.prod(s.shape)) for s in self._env.observation_spec().values())
        self.observation_space = spaces.Box(-np.inf, np.inf, (size,), np.float64)

    @staticmethod
    def _flat(observation) -> np.ndarray:
        return np.concatenate([np.asarray(v, dtype=np.float64).ravel() for v in observation.values()])

    def random_state(self) -> dict:
        """The suite task's generator, the only randomness of an episode, as plain python."""
        from agents.rng import get_rng_state

        return get_rng_state(self._env.task.random)

    def set_random_state(self, state: dict) -> None:
        from agents.rng import set_rng_state

        set_rng_state(self._env.task.random, state)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        # Kept so a checkpoint taken after this reset can replay it on resume.
        self.random_state_before_reset = self.random_state()
        return self._flat(self._env.reset().observation), {}

    def step(self, action):
        timestep = self._env.step(action)
        terminated = timestep.last() and timestep.discount == 0.0
        truncated = timestep.last() and not terminated
        return self._flat(timestep.observation), float(timestep.reward), terminated, truncated, {}


def _episode_return(env, agent) -> float:
    obs, _ = env.reset()
    total = 0.0
    while True:
        obs, reward, terminated, truncated, _ = env.step(agent.act(obs, explore=False))
        total += reward
        if terminated or truncated:
            return total


@dataclasses.dataclass(frozen=True)
class BridgeRun:
    task: str
    seed: int
    checkpoints: tuple
    """environment steps at which the greedy return is measured; the last is the budget"""
    eval_episodes: int = 10
    save_every: int = 50_000
    """environment steps between checkpoints (taken at the next episode end)"""
    agent: tuple = ()
    """DDPGConfig overrides as (name, value) pairs; the bridge itself uses none"""

    @property
    def name(self) -> str:
        return f"reacher-{self.task}-s{self.seed}"


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


class OtherLearnerError(ValueError):
    """A run directory holds a run trained with another DDPGConfig."""


def _check_same_learner(out: Path, saved: dict | None, cfg) -> None:
    """Refuse to resume or read back a run trained with another DDPGConfig (a returns.json written before
    it held the config passes)."""
    if saved is None:
        return
    wanted = json.loads(json.dumps(cfg.to_dict()))  # as stored: tuples read back as lists
    saved = json.loads(json.dumps(saved))
    changed = sorted(k for k in wanted.keys() | saved.keys() if wanted.get(k) != saved.get(k))
    if changed:
        raise OtherLearnerError(f"{out} holds a run trained with another agent config (differs in "
                                f"{', '.join(changed)}); resuming it would mix two learners: give this run its own --out")


def run(spec: BridgeRun, directory: str | Path) -> dict:
    """Train one (task, seed) run to its last checkpoint, resuming if it was cut short."""
    from agents import DDPG, DDPGConfig, ReplayBuffer
    from agents.loop import OffPolicyLoop
    from arm_mj import checkpoint

    out = Path(directory) / spec.name
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / "returns.json"
    budget = max(spec.checkpoints)
    cfg = DDPGConfig(**dict(spec.agent))
    if results_path.exists():
        done = json.loads(results_path.read_text())
        _check_same_learner(out, done.get("agent"), cfg)
        if all(str(c) in done["returns"] for c in spec.checkpoints):
            return done

    env, eval_env = DmControlEnv("reacher", spec.task, spec.seed), DmControlEnv("reacher", spec.task, 10_000 + spec.seed)
    agent = DDPG(env.observation_space.shape[0], env.action_space.low, env.action_space.high, cfg, seed=spec.seed)
    buffer = ReplayBuffer(cfg.buffer_size, env.observation_space.shape[0], env.action_space.shape[0], seed=spec.seed + 1)
    loop = OffPolicyLoop(env, agent, buffer)
    returns, wall_before = {}, 0.0
    if (out / "checkpoint.pt").exists():
        state = checkpoint.load(out)
        _check_same_learner(out, state["agent"]["config"], cfg)  # DDPG.state_dict() carries its config
        agent.load_state_dict(state["agent"])
        buffer.load_state_dict(state["buffer"])
        env.set_random_state(state["env_random"])
        eval_env.set_random_state(state["eval_env_random"])
        loop.restart_episode()
        loop.steps, wall_before, returns = state["step"], state["wall_time_s"], dict(state["returns"])
        print(f"  {spec.name}: resuming at step {loop.steps:,}", flush=True)
    started = time.perf_counter()
    wall = lambda: wall_before + time.perf_counter() - started  # noqa: E731

    def results() -> dict:
        return {"task": spec.task, "seed": spec.seed, "returns": returns, "wall_time_s": round(wall(), 1),
                "eval_episodes": spec.eval_episodes, "agent": cfg.to_dict()}

    next_save = (loop.steps // spec.save_every + 1) * spec.save_every
    while loop.steps < budget:
        result = loop.step()
        if loop.steps in spec.checkpoints:
            returns[str(loop.steps)] = statistics.mean(_episode_return(eval_env, agent) for _ in range(spec.eval_episodes))
            _write_json(results_path, results())
            print(f"  {spec.name} step {loop.steps:,}: return {returns[str(loop.steps)]:.0f} "
                  f"({wall() / 60:.1f} min)", flush=True)
        # At episode ends only: the next episode is then replayed from the saved generator.
        if result.episode_over and (loop.steps >= next_save or loop.steps == budget):
            checkpoint.save({"agent": agent.state_dict(), "buffer": buffer.state_dict(),
                             "env_random": env.random_state_before_reset, "eval_env_random": eval_env.random_state(),
                             "step": loop.steps, "wall_time_s": wall(), "returns": returns}, out / "checkpoint.pt")
            next_save = (loop.steps // spec.save_every + 1) * spec.save_every
    return results()


def _run_worker(args) -> dict:
    spec, directory = args
    import torch

    torch.set_num_threads(1)  # one core per run; runs go side by side
    return run(spec, directory)


def _mean_std(values) -> str:
    """'mean ± sample std (n seeds)', the form of the published figures; '–' for none."""
    if not values:
        return "–"
    spread = f" ± {statistics.stdev(values):.0f}" if len(values) > 1 else ""
    return f"{statistics.mean(values):.0f}{spread} ({len(values)} seed{'s' if len(values) > 1 else ''})"


def table(directory: str | Path, tasks, checkpoints) -> str:
    """Markdown: mean and spread of the return over the seeds that reached each checkpoint, from the returns on disk."""
    lines = ["| task | " + " | ".join(f"{c:,} steps" for c in checkpoints) + " | published DDPG at 500k (10 seeds) |",
             "|---|" + "---:|" * len(checkpoints) + "---:|"]
    for task in tasks:
        found = [json.loads(p.read_text()) for p in sorted(Path(directory).glob(f"reacher-{task}-s*/returns.json"))]
        cells = []
        for c in checkpoints:
            values = [r["returns"][str(c)] for r in found if str(c) in r["returns"]]
            cells.append(_mean_std(values))
        mean, std = PUBLISHED_500K[task]
        lines.append(f"| reacher-{task} | " + " | ".join(cells) + f" | {mean} ± {std} |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.dmc_bridge", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["easy", "hard"])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--checkpoints", type=int, nargs="+", default=[100_000, 250_000, 500_000])
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--save-every", type=int, default=50_000, help="steps between resumable checkpoints")
    parser.add_argument("--jobs", type=int, default=None, help="runs at once (default: the core count)")
    parser.add_argument("--out", default=None, help="run directory (default runs/dmc_bridge[_gamma<G>][_quick])")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--gamma", type=float, default=None,
                        help="a diagnostic, not the bridge: train with this discount instead of the default "
                             "(default --out runs/dmc_bridge_gamma<G>)")
    return parser


def specs_from_args(args: argparse.Namespace) -> tuple[list[BridgeRun], Path]:
    if args.quick:
        args.seeds, args.checkpoints, args.eval_episodes, args.save_every = 1, [5_000, 10_000], 2, 5_000
    agent = () if args.gamma is None else (("gamma", args.gamma),)
    default_out = ("runs/dmc_bridge" + ("" if args.gamma is None else f"_gamma{args.gamma:g}")
                   + ("_quick" if args.quick else ""))
    specs = [BridgeRun(task, seed, tuple(sorted(args.checkpoints)), args.eval_episodes, args.save_every, agent)
             for task in args.tasks for seed in range(args.seeds)]
    return specs, Path(args.out or default_out)


def main(argv=None) -> None:
    from benchmarks.sweep import run_cells

    args = build_parser().parse_args(argv)
    specs, out = specs_from_args(args)
    started = time.perf_counter()
    try:
        run_cells(specs, out, args.jobs, worker=_run_worker)
    except OtherLearnerError as err:  # the message says what to do; other errors keep their traceback
        raise SystemExit(f"error: {err}") from None
    text = table(out, args.tasks, sorted(args.checkpoints))
    (out / "table.md").write_text(text + "\n")
    learner = "defaults, unchanged" if args.gamma is None else f"defaults but gamma = {args.gamma:g}: a diagnostic"
    print(f"\nour DDPG ({learner}) on dm_control reacher; episode return, mean ± std over the seeds "
          f"that reached each step, {args.eval_episodes} greedy episodes each; "
          f"{(time.perf_counter() - started) / 60:.1f} min\n")
    print(text)
    print(f"\nwrote {out / 'table.md'}")


if __name__ == "__main__":
    main()
