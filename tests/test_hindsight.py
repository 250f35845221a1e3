"""Hindsight goals (her_fraction): future rows of the same episode, the task's relabelling, the batch."""
from __future__ import annotations

import numpy as np
import pytest

from agents import DDPGConfig, ReplayBuffer
from arm_mj.env.gym_env import make_env
from arm_mj.run.loop import sample_batch


def _episodes(env, steps, seed=1):
    """(obs, next_obs, rewards, terminated, truncated) of `steps` random steps, over episode ends."""
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=seed)
    rows = []
    for _ in range(steps):
        nxt, r, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape[0]))
        rows.append((obs, nxt, r, term, trunc))
        obs = env.reset()[0] if term or trunc else nxt
    return [np.array(c) for c in zip(*rows)]


@pytest.mark.parametrize("model,mode", [("two_link", "kinematic"), ("four_link", "torque")])
def test_the_episodes_own_goal_gives_back_its_observations_and_rewards(model, mode):
    env = make_env(model, mode, max_episode_steps=60)
    task, n = env.unwrapped.task, env.unwrapped.task.n
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=1)
    goal = env.unwrapped.physics.target() / task.reach  # the goal from the base, / R as the points
    seen = []
    for _ in range(60):
        nxt, r, term, trunc, _ = env.step(rng.uniform(-1, 1, n))
        seen.append((obs, nxt, r))
        obs = nxt
    o, nx, r = (np.array(c, dtype=np.float32) for c in zip(*seen))
    achieved = np.zeros_like(nx)
    achieved[:, 2 * n - 2 : 2 * n] = goal
    o2, n2, r2 = task.relabel(o, nx, achieved)
    np.testing.assert_allclose(o2, o, atol=1e-6)
    np.testing.assert_allclose(n2, nx, atol=1e-6)
    np.testing.assert_allclose(r2, r, atol=1e-6)
    env.close()


def test_a_goal_where_the_finger_got_to_is_on_the_goal_with_the_on_goal_reward():
    env = make_env("three_link", "kinematic")
    n = 3
    obs, nxt, *_ = _episodes(env, 10)
    o2, n2, r2 = env.unwrapped.task.relabel(obs.astype(np.float32), nxt.astype(np.float32), nxt.astype(np.float32))
    np.testing.assert_array_equal(n2[:, 4 * n], 1.0)
    np.testing.assert_allclose(r2, 1.0, atol=1e-7)  # distance 0, +1 on the goal
    np.testing.assert_allclose(n2[:, 4 * n - 2 : 4 * n], 0.0, atol=1e-7)  # the finger's vector to it
    np.testing.assert_array_equal(n2[:, : 2 * n], nxt[:, : 2 * n].astype(np.float32))  # points stay
    env.close()


def test_the_tolerance_reward_has_no_hindsight_goals():
    env = make_env("two_link", "kinematic", reward="tolerance")
    with pytest.raises(ValueError, match="tutorial's distance reward"):
        env.unwrapped.task.relabel(np.zeros((1, 9)), np.zeros((1, 9)), np.zeros((1, 9)))


@pytest.mark.parametrize("stride", [1, 3])
def test_future_rows_stay_in_the_episode_and_the_horizon(stride):
    # Each env's episodes are 7 steps long; the envs' rows interleave by `stride`.
    buffer = ReplayBuffer(200, 1, 1, seed=0, stride=stride)
    steps = 40
    for t in range(steps):
        for e in range(stride):
            buffer.add([10 * e + t], [0.0], 0.0, [10 * e + t], False, t % 7 == 6)
    rows = np.arange(buffer.size)
    for horizon in (1, 4, 50):
        future = buffer.future_rows(np.repeat(rows, 20), horizon)
        start, end = np.repeat(rows, 20), future
        ahead = (end - start) // stride
        assert ((end - start) % stride == 0).all() and (ahead >= 0).all() and (ahead <= horizon).all()
        t = start // stride
        assert (t // 7 == (t + ahead) // 7).all()  # never past the episode's end
        assert (t + ahead < steps).all()  # nor past the newest row
        # Every step left within the horizon is drawn: episode-start rows reach min(6, horizon) ahead.
        assert ahead[t % 7 == 0].max() == min(6, horizon)


def test_a_batch_is_the_plain_one_without_hindsight_and_relabelled_with_it():
    env = make_env("two_link", "kinematic")
    obs, nxt, rewards, term, trunc = _episodes(env, 600)
    def filled(seed):
        buffer = ReplayBuffer(1000, obs.shape[1], 2, seed=seed)
        for row in zip(obs, np.zeros((len(obs), 2)), rewards, nxt, term, trunc):
            buffer.add(*row)
        return buffer

    cfg = DDPGConfig(batch_size=256, her_fraction=0.0)
    plain = filled(3).sample(256)
    same = sample_batch(filled(3), cfg, relabel=None)
    for a, b in zip(plain, same):
        assert (a is None and b is None) or np.array_equal(a, b)

    calls = []
    def relabel(o, n, achieved):
        calls.append(len(o))
        return env.unwrapped.task.relabel(o, n, achieved)

    batch = sample_batch(filled(3), DDPGConfig(batch_size=256, her_fraction=1.0), relabel)
    assert calls == [256] and not batch.terminated.any()
    assert np.array_equal(batch.obs[:, :4], plain.obs[:, :4])  # the same rows: points stay
    assert not np.array_equal(batch.obs[:, 4:8], plain.obs[:, 4:8])  # their vectors point elsewhere
    sample_batch(filled(3), DDPGConfig(batch_size=256, her_fraction=0.5), relabel)
    assert 80 < calls[-1] < 176
    env.close()


def test_hindsight_needs_a_relabeller_and_one_step_returns(tmp_path):
    from arm_mj.run.loop import RunSpec, Schedule, train_agent

    with pytest.raises(ValueError, match="her_fraction needs a goal relabeler"):
        train_agent(RunSpec(lambda: make_env("two_link", "kinematic"), DDPGConfig(her_fraction=0.5), None,
                            tmp_path / "r", Schedule.every(100, 100, 100), seed=0))
    with pytest.raises(ValueError, match="her_fraction needs n_step = 1"):
        DDPGConfig(her_fraction=0.5, n_step=3)
