"""The chain_angles option: joint angles read off the arm's points, as the agent's extra input."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from agents import DDPG, DDPGConfig
from agents.features import chain_angles
from arm_mj.env.gym_env import make_env
from arm_mj.run.policy import agent_from_state


@pytest.mark.parametrize("model,mode", [("two_link", "kinematic"), ("four_link", "kinematic"), ("three_link", "torque"),
                                        ("five_link", "position")])
def test_the_features_are_the_joint_angles_the_physics_holds(model, mode):
    env = make_env(model, mode)
    obs, _ = env.reset(seed=3)
    n = env.unwrapped.task.n
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs, *_ = env.step(rng.uniform(-1, 1, n))
        features = chain_angles(torch.as_tensor(obs, dtype=torch.float64), n).numpy()
        angles = env.unwrapped.physics.joint_angles()
        np.testing.assert_allclose(features, np.concatenate([np.cos(angles), np.sin(angles)]), atol=1e-9)
    env.close()


def test_a_folded_chain_by_hand():
    # Links of 1 along x, then up, then back along -x: joint angles 0, +90, +90 degrees.
    obs = torch.tensor([[1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.5]])
    np.testing.assert_allclose(chain_angles(obs, 3)[0].numpy(), [1, 0, 0, 0, 1, 1], atol=1e-7)


def test_the_networks_take_the_features_and_a_checkpoint_brings_them_back():
    cfg = DDPGConfig(actor_hidden=(16,), critic_hidden=(16,), batch_size=32, chain_angles=2)
    agent = DDPG(9, -np.ones(2), np.ones(2), cfg, device="cpu", seed=0)
    assert agent.actor.net[0].in_features == 9 + 4 and agent.critic.net[0].in_features == 9 + 4 + 2
    obs = np.random.default_rng(1).uniform(-1, 1, (5, 9)).astype(np.float32)
    state = {"obs_dim": 9, "agent": {**agent.state_dict(), "config": cfg.to_dict()}}
    back = agent_from_state(state, type("Space", (), {"low": -np.ones(2), "high": np.ones(2)}))
    np.testing.assert_array_equal(back.act_batch(obs, explore=False), agent.act_batch(obs, explore=False))
    # The features follow the points: moving only the second point turns the second joint.
    moved = obs.copy()
    moved[:, 2:4] += 0.5
    assert not np.array_equal(agent._norm(torch.as_tensor(moved))[:, 9:], agent._norm(torch.as_tensor(obs))[:, 9:])


def test_a_chain_longer_than_the_observation_is_refused():
    with pytest.raises(ValueError, match="chain_angles = 5 needs 10 observation values"):
        DDPG(9, -np.ones(2), np.ones(2), DDPGConfig(chain_angles=5), device="cpu")
    with pytest.raises(ValueError, match="chain_angles must be zero or more"):
        DDPGConfig(chain_angles=-1)
