"""Curled training starts (ReachTask's `curled_starts`, `--curled-starts`): the share of episodes
that start with every limited joint bent one way, in the single env, the vector env and the
training run, while the held-out evaluation keeps the uniform starts."""

import functools

import gymnasium as gym
import numpy as np
import pytest

import arm_mj  # noqa: F401  (registers the ids)
from arm_mj.env.gym_env import make_env
from arm_mj.env.registration import env_id
from arm_mj.run.config import TrainConfig


def _starts(env, seeds):
    physics = env.unwrapped.physics
    angles = []
    for seed in seeds:
        env.reset(seed=seed)
        angles.append(physics.joint_angles().copy())
    return np.array(angles)


def _curled(angles, limited):
    bends = np.sign(angles[:, limited])
    return np.abs(bends.sum(axis=1)) == len(limited)


@pytest.mark.parametrize("mode", ["kinematic", "torque"])
def test_at_share_one_every_start_is_the_uniform_draw_turned_to_one_side(mode):
    uniform, curled = make_env("five_link", mode), make_env("five_link", mode, curled_starts=1.0)
    ranges = uniform.unwrapped.physics.arm.joint_ranges
    limited = np.flatnonzero(np.isfinite(ranges[:, 1]))
    seeds = range(200)
    a, b = _starts(uniform, seeds), _starts(curled, seeds)
    assert _curled(b, limited).all()
    assert _curled(a, limited).mean() < 0.25  # 2 of 16 sign patterns: uniform starts are mostly not curled
    # The same draw, each limited joint's magnitude kept, the free shoulder untouched.
    np.testing.assert_allclose(np.abs(b[:, limited]), np.abs(a[:, limited]), atol=1e-9)
    np.testing.assert_allclose(b[:, 0], a[:, 0], atol=1e-9)
    assert (b[:, limited] >= ranges[limited, 0] - 1e-9).all() and (b[:, limited] <= ranges[limited, 1] + 1e-9).all()
    # Both sides are drawn.
    sides = np.sign(b[:, limited[0]])
    assert 0.35 < (sides > 0).mean() < 0.65


def test_a_share_curls_about_that_share_of_the_starts_on_top_of_the_uniform_ones():
    env = make_env("five_link", "kinematic", curled_starts=0.5)
    limited = np.flatnonzero(np.isfinite(env.unwrapped.physics.arm.joint_ranges[:, 1]))
    share = _curled(_starts(env, range(600)), limited).mean()
    expected = 0.5 + 0.5 * 2 / 2 ** len(limited)  # the forced half, and the uniform half's own curled ones
    assert abs(share - expected) < 0.06, share


def test_at_share_zero_the_starts_and_goals_are_the_uniform_env_s():
    from gymnasium.utils import seeding

    plain, zero = make_env("four_link", "torque"), make_env("four_link", "torque", curled_starts=0.0)
    physics, task = zero.unwrapped.physics, zero.unwrapped.task
    ranges = physics.arm.joint_ranges
    low, high = np.where(np.isinf(ranges), np.sign(ranges) * np.pi, ranges).T
    for seed in range(5):
        np.testing.assert_array_equal(plain.reset(seed=seed)[0], zero.reset(seed=seed)[0])
        # The seed's generator draws the pose and then the goal, nothing between them.
        rng = seeding.np_random(seed)[0]
        np.testing.assert_allclose(physics.joint_angles(), rng.uniform(low, high), atol=1e-12)
        task.random = rng
        np.testing.assert_allclose(physics.target(), task.sample_goal(), atol=1e-12)


@pytest.mark.parametrize("mode", ["kinematic", "torque"])
def test_the_vector_env_draws_the_single_envs_curled_starts(mode):
    name = env_id("four_link", mode)
    vec = gym.make_vec(name, num_envs=4, curled_starts=0.5, max_episode_steps=3)
    singles = [gym.make(name, curled_starts=0.5, max_episode_steps=3) for _ in range(4)]
    obs, _ = vec.reset(seed=10)
    expected = np.stack([env.reset(seed=10 + i)[0] for i, env in enumerate(singles)])
    np.testing.assert_allclose(obs, expected, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(7):  # past two same-step autoresets of every arm
        actions = rng.uniform(-1, 1, vec.action_space.shape).astype(np.float32)
        obs, *_ = vec.step(actions)
        rows = []
        for env, action in zip(singles, actions):
            o, _, term, trunc, _ = env.step(action)
            rows.append(env.reset()[0] if term or trunc else o)
        np.testing.assert_allclose(obs, np.stack(rows), atol=1e-12)


@pytest.mark.parametrize("bad", [1.5, -0.1, float("nan"), True, "half"])
def test_a_share_outside_zero_to_one_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="curled_starts"):
        make_env("three_link", "kinematic", curled_starts=bad)
    with pytest.raises(ValueError, match="curled_starts"):
        TrainConfig(curled_starts=bad)


def test_a_run_trains_on_curled_starts_and_is_evaluated_on_uniform_ones(tmp_path, monkeypatch):
    from arm_mj.run import training
    from arm_mj.run.config import default_agent_config

    made = []

    def recording(factory, kind):
        @functools.wraps(factory)
        def make(*args, **kwargs):
            made.append((kind, kwargs.get("curled_starts", 0.0)))
            return factory(*args, **kwargs)
        return make

    monkeypatch.setattr(training, "make_env", recording(training.make_env, "single"))
    monkeypatch.setattr(training, "make_vector_env", recording(training.make_vector_env, "vector"))
    cfg = TrainConfig(model="three_link", mode="kinematic", total_steps=120, eval_every=120, eval_episodes=2,
                      num_envs=2, curled_starts=0.75, out=str(tmp_path / "run"), threads=1)
    agent = default_agent_config(actor_hidden=(16,), critic_hidden=(16,), batch_size=16, learning_starts=40)
    summary = training.train(cfg, agent, progress=False)
    assert ("vector", 0.75) in made
    assert {share for kind, share in made if kind == "single"} == {0.0}  # the held-out evaluation's envs
    assert summary["config"]["train"]["curled_starts"] == 0.75


@pytest.mark.parametrize("mode", ["kinematic", "torque"])
def test_the_vector_env_resumes_curled_starts_bit_for_bit(mode):
    from test_vector import check_resume  # the vector env's own resume check, with curled starts

    check_resume("four_link", mode, curled_starts=0.5)
