"""Held-out evaluation: a fixed set of goals and initial poses, the greedy
policy, and the numbers that say whether the arm learned."""

from __future__ import annotations

import numpy as np

from arm_mj.env.rollout import EpisodeResult, run_episode, run_episodes

EVAL_SEED = 2_000_000_000
"""episode i of the test set is reset(seed=EVAL_SEED + i); training seeds stay far below"""

VALIDATION_SEED = 1_000_000_000
"""episode i of the validation set is reset(seed=VALIDATION_SEED + i)"""

GOAL_SETS = {"validation": VALIDATION_SEED, "test": EVAL_SEED}
"""the held-out goal sets by name and their first reset seed: hyperparameters are chosen on
validation, figures are reported on test; the two stay disjoint up to MAX_EPISODES episodes each"""

MAX_EPISODES = VALIDATION_SEED
"""the most episodes a goal set holds, so that validation's seeds never reach test's"""


def goal_set_seed(goal_set: str) -> int:
    """The first reset seed of the named goal set."""
    try:
        return GOAL_SETS[goal_set]
    except KeyError:
        raise ValueError(f"goal set must be one of {', '.join(GOAL_SETS)}, got {goal_set!r}") from None

EVAL_FIELDS = ("success_rate", "median_steps_to_success", "mean_final_distance", "mean_return")
"""the summary values a training run writes to eval.csv"""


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
        # Saturated actions after reaching: the chatter of a policy trapped in tanh's flat tails.
        "saturated_share_after_reach": (sum(r.saturated_after_reach for r in results)
                                        / max(1, sum(r.steps_after_reach for r in results))),
        # The two ways a reaching policy fails, counted over the failed episodes.
        "failures_never_reached": sum(not r.success and r.first_on_goal is None for r in results),
        "failures_reached_not_held": sum(not r.success and r.first_on_goal is not None for r in results),
        "failures_ended_at_joint_limit": sum(not r.success and r.ended_at_limit for r in results),
    }


def evaluate(env, policy, episodes: int = 100, seed: int = EVAL_SEED) -> tuple[dict, list[EpisodeResult]]:
    """The held-out set: the same goals and poses for every run on the same env."""
    results = [run_episode(env, policy, seed + i) for i in range(episodes)]
    return summarize(results), results


def evaluate_batched(envs, batch_policy, episodes: int = 100, seed: int = EVAL_SEED) -> tuple[dict, list[EpisodeResult]]:
    """The held-out set of `evaluate`, len(envs) episodes at a time with one batched policy call per step."""
    results = run_episodes(envs, batch_policy, [seed + i for i in range(episodes)])
    return summarize(results), results


class HeldOutEvaluator:
    """An arm's evaluator: a held-out goal set (`goal_set`, validation or test) on its own env.

    With `make_env` (a factory of more envs like `env`) and a policy that has a
    `batch` method, the episodes run `width` at a time, one batched actor forward
    per step. Stateless between calls (every evaluation replays the same
    seeds), so a resumed run evaluates exactly as an uninterrupted one.
    """

    fields = EVAL_FIELDS

    def __init__(self, env, episodes: int = 100, make_env=None, width: int = 100, goal_set: str = "test"):
        if not 1 <= episodes <= MAX_EPISODES:
            raise ValueError(f"episodes must be between 1 and {MAX_EPISODES:,}, got {episodes!r}")
        self.env, self.episodes = env, episodes
        self.goal_set, self.seed = goal_set, goal_set_seed(goal_set)
        self.make_env, self.width = make_env, max(1, min(width, episodes))
        self._spare_envs: list = []

    def __call__(self, policy, step: int) -> dict:
        summary, _ = self.run(policy)
        return summary

    def run(self, policy) -> tuple[dict, list[EpisodeResult]]:
        """(summary, per-episode results) of the held-out set."""
        batch = getattr(policy, "batch", None)
        if self.make_env is None or batch is None:
            return evaluate(self.env, policy, self.episodes, self.seed)
        while len(self._spare_envs) < self.width - 1:
            self._spare_envs.append(self.make_env())
        return evaluate_batched([self.env, *self._spare_envs], batch, self.episodes, self.seed)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass

    def close(self) -> None:
        for env in (self.env, *self._spare_envs):
            env.close()
