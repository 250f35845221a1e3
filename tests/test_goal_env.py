"""The goal-conditioned observation: gym.make(id, observation="goal"), its Dict space and compute_reward."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import arm_mj  # noqa: F401  (registers the ids)

MODES = ("kinematic", "position", "torque")


def _goal_rollout(name, steps, **kwargs):
    """(achieved, desired, rewards, flat observations) of a rollout of the goal env and of the flat env
    on the same seeds and actions; the goal starts at the finger, so that the finger is on it, leaves it
    and comes back."""
    goal_env, flat_env = gym.make(name, observation="goal", **kwargs), gym.make(name, **kwargs)
    actions = np.random.default_rng(3)
    achieved, desired, rewards, observations = [], [], [], []
    episode = 0
    while len(rewards) < steps:
        obs, _ = goal_env.reset(seed=episode)
        options = {"goal": obs["achieved_goal"] - goal_env.unwrapped.physics.base}
        obs, _ = goal_env.reset(seed=episode, options=options)
        flat, _ = flat_env.reset(seed=episode, options=options)
        observations.append((obs, flat))
        for _ in range(40):
            action = (0.3 * actions.uniform(-1, 1, goal_env.action_space.shape)).astype(np.float32)
            obs, reward, terminated, truncated, info = goal_env.step(action)
            flat, flat_reward, *_ = flat_env.step(action)
            assert reward == flat_reward
            assert goal_env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == reward
            achieved.append(obs["achieved_goal"]), desired.append(obs["desired_goal"]), rewards.append(reward)
            observations.append((obs, flat))
            if terminated or truncated:
                break
        episode += 1
    return goal_env.unwrapped, np.array(achieved), np.array(desired), np.array(rewards), observations


@pytest.mark.parametrize("goal_mode", ["random", "square", "moving"])
@pytest.mark.parametrize("reward", ["tutorial", "tolerance"])
@pytest.mark.parametrize("mode", MODES)
def test_compute_reward_is_the_env_reward_step_for_step_and_in_batches(mode, reward, goal_mode):
    env, achieved, desired, rewards, observations = _goal_rollout(
        f"arm_mj/TwoLink{mode.title()}-v0", 120, reward=reward, goal_mode=goal_mode, hold_steps=1000)
    if reward == "tutorial":
        on = rewards > 0  # the on-goal bonus outweighs the distance term
        assert 0 < on.sum() < len(rewards), "the rollout must be on the goal and off it"
    batch = env.compute_reward(achieved, desired, [{}] * len(rewards))
    nested = env.compute_reward(achieved.reshape(4, 30, 2), desired.reshape(4, 30, 2), None)
    assert batch.shape == (120,) and nested.shape == (4, 30)
    if reward == "tutorial":
        assert np.array_equal(batch, rewards) and np.array_equal(nested.ravel(), rewards)
    else:  # numpy's vectorised exp may round the tolerance's Gaussian an ulp off the scalar one
        np.testing.assert_allclose(batch, rewards, rtol=0, atol=1e-15)
        np.testing.assert_allclose(nested.ravel(), rewards, rtol=0, atol=1e-15)
    n = env.task.n
    kept = np.r_[0 : 2 * n, 4 * n + 1 : env.task.obs_size]
    for obs, flat in observations:
        assert np.array_equal(obs["observation"], flat[kept])
        assert env.observation_space.contains(obs)


def test_a_relabelled_goal_at_the_finger_earns_the_on_goal_reward():
    env = gym.make("arm_mj/ThreeLinkTorque-v0", observation="goal").unwrapped
    obs, _ = env.reset(seed=0)
    finger = obs["achieved_goal"]
    assert env.compute_reward(finger, finger, {}) == 1.0  # distance 0, on the goal
    far = finger + [0.5, 0.0]
    assert env.compute_reward(finger, far, {}) == pytest.approx(-0.5 / (2 * env.task.reach) + 0.0, abs=1e-15)
    edge = env.task.half_size
    pairs = env.compute_reward(np.stack([finger, finger]), np.stack([finger + [0.999 * edge, 0], finger + [edge, 0]]))
    reach = env.task.reach  # strictly inside the square, then on its edge: the bonus, then none
    np.testing.assert_allclose(pairs, [1 - 0.999 * edge / (2 * reach), -edge / (2 * reach)], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        env.compute_reward(np.zeros(3), np.zeros(3), {})


@pytest.mark.parametrize("mode", MODES)
def test_the_goal_env_terminates_and_truncates_as_the_flat_env(mode):
    name = f"arm_mj/TwoLink{mode.title()}-v0"
    goal_env, flat_env = gym.make(name, observation="goal", hold_steps=3), gym.make(name, hold_steps=3)
    ends = []
    for env in (goal_env, flat_env):
        obs, _ = env.reset(seed=5, options={"goal": (0.1, 0.1)})
        actions = np.random.default_rng(0)
        for step in range(400):
            _, _, terminated, truncated, info = env.step(np.float32(0.5) * actions.uniform(-1, 1, 2).astype(np.float32))
            if terminated or truncated:
                break
        ends.append((step, terminated, truncated, info["hold"]))
    assert ends[0] == ends[1] and (ends[0][1] or ends[0][2])


@pytest.mark.parametrize("name", ["arm_mj/TwoLinkTorque-v0", "arm_mj/ThreeLinkKinematic-v0"])
def test_check_env_passes_on_the_goal_env(name):
    env = gym.make(name, observation="goal")
    assert isinstance(env.observation_space, gym.spaces.Dict)
    assert set(env.observation_space) == {"observation", "achieved_goal", "desired_goal"}
    check_env(env.unwrapped)


def test_the_flat_observation_is_the_default_and_unchanged():
    default, flat = gym.make("arm_mj/ThreeLinkTorque-v0"), gym.make("arm_mj/ThreeLinkTorque-v0", observation="flat")
    assert default.observation_space == flat.observation_space and default.observation_space.shape == (16,)
    a, _ = default.reset(seed=2)
    b, _ = flat.reset(seed=2)
    assert a.tobytes() == b.tobytes()
    for _ in range(5):
        action = default.action_space.sample()
        assert default.step(action)[0].tobytes() == flat.step(action)[0].tobytes()


@pytest.mark.parametrize("make", [
    lambda: gym.make("arm_mj/TwoLinkTorque-v0", observation="dict"),
    lambda: gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=2, observation="dict"),
])
def test_an_unknown_observation_names_the_choices(make):
    with pytest.raises(ValueError, match="unknown observation 'dict': choose one of 'flat', 'goal'"):
        make()


def test_the_vector_env_refuses_the_goal_observation_and_sync_vectorisation_gives_it():
    with pytest.raises(ValueError, match="vectorization_mode='sync'"):
        gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=2, observation="goal")
    envs = gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=2, observation="goal", vectorization_mode="sync")
    obs, _ = envs.reset(seed=0)
    assert obs["observation"].shape == (2, 6) and obs["achieved_goal"].shape == (2, 2)
    single = gym.make("arm_mj/TwoLinkTorque-v0", observation="goal")
    first, _ = single.reset(seed=1)
    assert np.array_equal(obs["desired_goal"][1], first["desired_goal"])
    envs.close()


def test_sb3_env_checker_passes_on_the_goal_env():
    env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make("arm_mj/TwoLinkTorque-v0", observation="goal")
    env_checker.check_env(env.unwrapped, warn=True)


def test_sb3_sac_with_her_trains_on_the_goal_env_unmodified():
    sb3 = pytest.importorskip("stable_baselines3")
    env = gym.make("arm_mj/TwoLinkTorque-v0", observation="goal")
    model = sb3.SAC("MultiInputPolicy", env, replay_buffer_class=sb3.HerReplayBuffer, learning_starts=210,
                    batch_size=32, policy_kwargs={"net_arch": [16, 16]}, seed=0)
    model.learn(240)  # past the first 200-step episode, which HER needs to relabel
    samples = model.replay_buffer.sample(64, env=model.get_vec_normalize_env())
    goals = {key: samples.next_observations[key].numpy() for key in ("achieved_goal", "desired_goal")}
    relabelled = env.unwrapped.compute_reward(goals["achieved_goal"], goals["desired_goal"], None)
    assert np.array_equal(samples.rewards.numpy().ravel(), relabelled.astype(np.float32))
