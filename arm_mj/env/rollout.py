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


def run_episode(env, policy: Callable[[np.ndarray], np.ndarray], seed: int, on_step=None) -> EpisodeResult:
    """One episode of `policy` on a Gymnasium env from reset(seed=seed).

    `on_step(env, obs, info)` is called after the reset and after every step
    (video recording uses it).
    """
    obs, info = env.reset(seed=seed)
    if on_step is not None:
        on_step(env, obs, info)
    total, steps, first_on_goal, exits, was_on = 0.0, 0, None, 0, bool(info["on_goal"])
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        total += float(reward)
        if first_on_goal is None and info["on_goal"]:
            first_on_goal = steps
        exits += int(was_on and not info["on_goal"] and first_on_goal is not None)
        was_on = bool(info["on_goal"])
        if on_step is not None:
            on_step(env, obs, info)
        if terminated or truncated:
            physics = getattr(getattr(env, "unwrapped", env), "physics", None)
            at_limit = bool(physics.joints_at_limit().any()) if hasattr(physics, "joints_at_limit") else False
            return EpisodeResult(bool(info["is_success"]), steps, float(info["distance"]), total, first_on_goal,
                                 exits, at_limit)
