"""Held-out evaluation bookkeeping, on a scripted stand-in env."""

import numpy as np
import pytest
from gymnasium import spaces

from arm_mj.env.rollout import run_episode
from arm_mj.run.heldout import EVAL_SEED, evaluate, summarize


class ScriptedEnv:
    """Replays an on-goal sequence; the last step terminates if `success`."""

    action_space = spaces.Box(np.array([-1.0, -2.0], np.float32), np.array([1.0, 0.0], np.float32))

    def __init__(self, on_goal, success):
        self.on_goal, self.success = on_goal, success
        self.seeds = []

    def reset(self, seed=None):
        self.seeds.append(seed)
        self.t = 0
        return np.zeros(3), {"on_goal": False}

    def step(self, action):
        self.t += 1
        done = self.t == len(self.on_goal)
        info = {"on_goal": self.on_goal[self.t - 1], "is_success": done and self.success, "distance": 0.01 * self.t}
        return np.zeros(3), float(info["on_goal"]), done and self.success, done and not self.success, info


def test_episode_result_counts_first_reach_and_exits():
    env = ScriptedEnv([False, False, True, True, False, True, False, False, True], success=False)
    result = run_episode(env, lambda obs: np.zeros(2), seed=5)
    assert (result.steps, result.first_on_goal, result.exits, result.success) == (9, 3, 2, False)
    assert result.total_reward == 4.0 and result.final_distance == pytest.approx(0.09)


def test_saturated_actions_are_counted_after_the_first_reach_against_each_component_s_bounds():
    env = ScriptedEnv([False, True, False, True, True, False], success=False)
    # Step 1 (before the reach) is saturated and not counted. After it, the second component's
    # range is [-2, 0]: -1 is its centre, -1.9995 is past 0.999 of its half range, -0.002 short of it.
    actions = iter([[1.0, -1.0], [0.0, -1.0], [-1.0, -1.0], [0.5, -1.9995], [0.5, -0.002], [0.998, -1.0]])
    result = run_episode(env, lambda obs: np.array(next(actions), np.float32), seed=0)
    assert (result.first_on_goal, result.steps_after_reach, result.saturated_after_reach) == (2, 4, 2)
    summary = summarize([result, run_episode(ScriptedEnv([False] * 3, success=False), lambda o: np.ones(2), seed=0)])
    assert summary["saturated_share_after_reach"] == 0.5  # an episode that never reached adds no steps


def test_held_out_set_is_fixed_and_summarised():
    env = ScriptedEnv([True] * 4, success=True)
    summary, results = evaluate(env, lambda obs: np.zeros(2), episodes=3)
    assert env.seeds == [EVAL_SEED, EVAL_SEED + 1, EVAL_SEED + 2]
    assert summary["success_rate"] == 1.0 and summary["median_steps_to_success"] == 4.0
    assert summary["mean_exits_after_reach"] == 0.0 and summary["reached_share"] == 1.0
    mixed = summarize(results + [run_episode(ScriptedEnv([False] * 5, success=False), lambda o: o, seed=0)])
    assert mixed["success_rate"] == 0.75 and mixed["reached_share"] == 0.75
    assert (mixed["failures_never_reached"], mixed["failures_reached_not_held"]) == (1, 0)
    assert mixed["failures_ended_at_joint_limit"] == 0  # a scripted env has no physics to ask


def test_a_policy_pressing_the_elbow_on_its_stop_is_counted_as_ending_at_the_limit():
    from arm_mj.env.gym_env import make_env

    env = make_env("two_link", "kinematic")
    try:
        # Fold the elbow as far as it goes and never move the shoulder: the finger circles
        # nothing, so almost every held-out goal is missed with the elbow on its stop.
        summary, results = evaluate(env, lambda obs: np.array([0.0, -1.0], np.float32), episodes=5)
        assert summary["success_rate"] == 0.0
        assert summary["failures_ended_at_joint_limit"] == 5 and all(r.ended_at_limit for r in results)
        free, _ = evaluate(env, lambda obs: np.zeros(2, np.float32), episodes=5)
        assert free["failures_ended_at_joint_limit"] == 0  # random start poses are off the stops
        physics = env.unwrapped.physics
        low, high = physics.arm.joint_ranges.T
        physics.set_joint_angles([0.0, high[1]])
        assert physics.joints_at_limit().tolist() == [False, True]
        physics.set_joint_angles([10.0, 0.5 * (low[1] + high[1])])  # the shoulder has no stops
        assert physics.joints_at_limit().tolist() == [False, False]
    finally:
        env.close()


def _elementwise_policy(obs):
    # Row by row and batched give the same bits: no matrix product to reorder sums.
    return np.clip(3.0 * obs[..., 4:6] + 0.5 * np.sin(7.0 * obs[..., :2]), -1.0, 1.0).astype(np.float32)


@pytest.mark.parametrize("mode", ["kinematic", "torque"])
def test_lockstep_episodes_are_the_one_at_a_time_episodes(mode):
    from arm_mj.env.gym_env import make_env
    from arm_mj.env.rollout import run_episodes
    from arm_mj.run.heldout import HeldOutEvaluator, evaluate_batched

    env = make_env("two_link", mode, max_episode_steps=40)
    one_by_one = [run_episode(env, _elementwise_policy, EVAL_SEED + i) for i in range(10)]
    envs = [make_env("two_link", mode, max_episode_steps=40) for _ in range(4)]  # 10 episodes in 3 waves
    calls = []

    def batch_policy(obs):
        calls.append(len(obs))
        return _elementwise_policy(obs)

    assert run_episodes(envs, batch_policy, [EVAL_SEED + i for i in range(10)]) == one_by_one
    assert max(calls) == 4 and len(calls) <= 3 * 40  # one call per lockstep step, never one per env
    summary, results = evaluate_batched(envs, _elementwise_policy, episodes=10)
    assert results == one_by_one and summary == summarize(one_by_one)

    class Batched:
        def __call__(self, obs):
            raise AssertionError("an evaluator with spare envs acts in batches")

        batch = staticmethod(_elementwise_policy)

    evaluator = HeldOutEvaluator(env, 10, lambda: make_env("two_link", mode, max_episode_steps=40), width=5)
    assert evaluator(Batched(), step=0) == summarize(one_by_one)
    assert len(evaluator._spare_envs) == 4
    evaluator.close()


def test_validation_and_test_goal_sets_are_disjoint():
    from arm_mj.env.gym_env import make_env
    from arm_mj.run.heldout import GOAL_SETS, MAX_EPISODES, goal_set_seed

    validation, test = goal_set_seed("validation"), goal_set_seed("test")
    assert set(GOAL_SETS) == {"validation", "test"}
    assert validation + MAX_EPISODES <= test  # every validation seed below every test seed
    env = make_env("three_link", "torque")
    # goal and start pose both live in the first observation
    goals = {name: [tuple(np.round(env.reset(seed=seed + i)[0], 12)) for i in range(50)]
             for name, seed in GOAL_SETS.items()}
    assert not set(goals["validation"]) & set(goals["test"])
    with pytest.raises(ValueError, match="goal set must be one of"):
        goal_set_seed("train")


def test_evaluator_replays_its_goal_set():
    from arm_mj.run.heldout import VALIDATION_SEED, HeldOutEvaluator

    env = ScriptedEnv([True] * 4, success=True)
    HeldOutEvaluator(env, 3, goal_set="validation").run(lambda obs: np.zeros(2))
    assert env.seeds == [VALIDATION_SEED, VALIDATION_SEED + 1, VALIDATION_SEED + 2]
