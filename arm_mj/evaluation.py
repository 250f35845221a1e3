"""Held-out evaluation: a fixed set of goals and initial poses, the greedy
policy, and the numbers that say whether the arm learned."""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

EVAL_SEED = 2_000_000_000
"""episode i of the held-out set is reset(seed=EVAL_SEED + i); training seeds stay far below"""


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
    (video rendering uses it).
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


def summarize(results: list[EpisodeResult]) -> dict:
    successes = [r for r in results if r.success]
    return {
        "episodes": len(results),
        "success_rate": len(successes) / len(results),
        "median_steps_to_success": float(np.median([r.steps for r in successes])) if successes else None,
        "median_final_distance": float(np.median([r.final_distance for r in results])),
        "mean_final_distance": float(np.mean([r.final_distance for r in results])),
        "mean_return": float(np.mean([r.total_reward for r in results])),
        "reached_share": float(np.mean([r.first_on_goal is not None for r in results])),
        "mean_exits_after_reach": float(np.mean([r.exits for r in results])),
        # The two ways a reaching policy fails, counted over the failed episodes.
        "failures_never_reached": sum(not r.success and r.first_on_goal is None for r in results),
        "failures_reached_not_held": sum(not r.success and r.first_on_goal is not None for r in results),
        "failures_ended_at_joint_limit": sum(not r.success and r.ended_at_limit for r in results),
    }


def evaluate(env, policy, episodes: int = 100, seed: int = EVAL_SEED) -> tuple[dict, list[EpisodeResult]]:
    """The held-out set: the same goals and poses for every run on the same env."""
    results = [run_episode(env, policy, seed + i) for i in range(episodes)]
    return summarize(results), results
