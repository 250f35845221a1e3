"""A bridge to published scores: our DDPG, unchanged, on dm_control's reacher.

    python -m benchmarks.dmc_bridge [--tasks easy hard] [--seeds 3] [--checkpoints 100000 250000 500000]
    python -m benchmarks.dmc_bridge --quick           # minutes: 10k steps, 1 seed, return at 5k and 10k

Reports the mean episode return (10 greedy episodes, 1000 steps each) at each
checkpoint, against the published DDPG figures at 500k steps, mean of 10
seeds (danijar/dreamerv3 score files): 964 +- 12 (easy), 974 +- 16 (hard).
"""

from __future__ import annotations

import argparse
import statistics
import time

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

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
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


def run(task: str, seed: int, checkpoints: list[int], eval_episodes: int) -> dict[int, float]:
    from agents import DDPG, DDPGConfig, ReplayBuffer
    from agents.loop import OffPolicyLoop

    env, eval_env = DmControlEnv("reacher", task, seed), DmControlEnv("reacher", task, 10_000 + seed)
    cfg = DDPGConfig()
    agent = DDPG(env.observation_space.shape[0], env.action_space.low, env.action_space.high, cfg, seed=seed)
    buffer = ReplayBuffer(min(cfg.buffer_size, max(checkpoints)), env.observation_space.shape[0],
                          env.action_space.shape[0], seed=seed + 1)
    loop = OffPolicyLoop(env, agent, buffer)
    returns, started = {}, time.perf_counter()
    while loop.steps < max(checkpoints):
        loop.step()
        if loop.steps in checkpoints:
            returns[loop.steps] = statistics.mean(_episode_return(eval_env, agent) for _ in range(eval_episodes))
            print(f"  reacher-{task} seed {seed} step {loop.steps:,}: return {returns[loop.steps]:.0f} "
                  f"({(time.perf_counter() - started) / 60:.1f} min)", flush=True)
    return returns


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.dmc_bridge", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["easy", "hard"])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--checkpoints", type=int, nargs="+", default=[100_000, 250_000, 500_000])
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.checkpoints, args.eval_episodes = 1, [5_000, 10_000], 2

    results = {task: [run(task, seed, args.checkpoints, args.eval_episodes) for seed in range(args.seeds)]
               for task in args.tasks}
    print(f"\nour DDPG (defaults, unchanged) on dm_control reacher; mean episode return over "
          f"{args.seeds} seed(s), {args.eval_episodes} greedy episodes each\n")
    print("| task | " + " | ".join(f"{c:,} steps" for c in args.checkpoints) + " | published DDPG at 500k (10 seeds) |")
    print("|---|" + "---:|" * len(args.checkpoints) + "---:|")
    for task, runs in results.items():
        cells = [f"{statistics.mean(r[c] for r in runs):.0f}" for c in args.checkpoints]
        mean, std = PUBLISHED_500K[task]
        print(f"| reacher-{task} | " + " | ".join(cells) + f" | {mean} ± {std} |")


if __name__ == "__main__":
    main()
