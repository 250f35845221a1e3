"""One episode of a policy on a Gymnasium env, and what it did: the rollout that
evaluation and video recording both run."""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np


@dataclasses.dataclass
class EpisodeResult:
    success: bool
    """the hold rule was met before the time limit"""
    steps: int
    """episode length; for a success, the step the hold rule was met"""
    final_distance: float
    """finger-to-goal distance at the last step (m)"""
    total_reward: float
    first_on_goal: int | None
    """the first step with the finger on the goal, None if never"""
    exits: int = 0
    """times the finger left the goal after first reaching it: a holding policy has ~0,
    one that hovers to dodge the hold termination has many"""
    ended_at_limit: bool = False
    """a joint was on one of its stops at the last step (a policy pressing a folded joint
    further into its stop never reaches the goal)"""


class _Episode:
    """What one episode did so far, step by step: run_episode and run_episodes keep the same books."""

    def __init__(self, info: dict):
        self.total, self.steps, self.first_on_goal, self.exits = 0.0, 0, None, 0
        self.was_on = bool(info["on_goal"])

    def step(self, reward: float, info: dict) -> None:
        self.steps += 1
        self.total += float(reward)
        if self.first_on_goal is None and info["on_goal"]:
            self.first_on_goal = self.steps
        self.exits += int(self.was_on and not info["on_goal"] and self.first_on_goal is not None)
        self.was_on = bool(info["on_goal"])

    def result(self, env, info: dict) -> EpisodeResult:
        physics = getattr(getattr(env, "unwrapped", env), "physics", None)
        at_limit = bool(physics.joints_at_limit().any()) if hasattr(physics, "joints_at_limit") else False
        return EpisodeResult(bool(info["is_success"]), self.steps, float(info["distance"]), self.total,
                             self.first_on_goal, self.exits, at_limit)


def run_episode(env, policy: Callable[[np.ndarray], np.ndarray], seed: int, on_step=None) -> EpisodeResult:
    """One episode of `policy` on a Gymnasium env from reset(seed=seed).

    `on_step(env, obs, info)` is called after the reset and after every step
    (video recording uses it).
    """
    obs, info = env.reset(seed=seed)
    if on_step is not None:
        on_step(env, obs, info)
    episode = _Episode(info)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        episode.step(reward, info)
        if on_step is not None:
            on_step(env, obs, info)
        if terminated or truncated:
            return episode.result(env, info)


def run_episodes(envs, batch_policy: Callable[[np.ndarray], np.ndarray], seeds) -> list[EpisodeResult]:
    """The episodes reset(seed=s) for each s in `seeds`, on len(envs) single envs in lockstep
    with one `batch_policy` call ((n, obs_dim) -> (n, act_dim)) per step for the envs still
    running: each episode is the one run_episode gives, for a policy that acts row by row."""
    seeds = list(seeds)
    results: list[EpisodeResult | None] = [None] * len(seeds)
    for start in range(0, len(seeds), len(envs)):
        wave = list(zip(range(start, min(start + len(envs), len(seeds))), envs))
        running = {}
        for index, env in wave:
            obs, info = env.reset(seed=seeds[index])
            running[index] = (env, obs, _Episode(info))
        while running:
            indices = list(running)
            actions = batch_policy(np.stack([running[i][1] for i in indices]))
            for index, action in zip(indices, actions):
                env, _, episode = running[index]
                obs, reward, terminated, truncated, info = env.step(action)
                episode.step(reward, info)
                if terminated or truncated:
                    results[index] = episode.result(env, info)
                    del running[index]
                else:
                    running[index] = (env, obs, episode)
    return results
