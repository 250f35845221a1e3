"""arm_mj.run.policy.CriticSearchPolicy: the greedy action unless the critic values a random
candidate more by over the margin; the same actions alone and in a batch; the evaluate flag."""

import json
import os
import subprocess
import sys

import numpy as np
import torch

from agents import DDPG, DDPGConfig
from arm_mj.run.policy import CriticSearchPolicy


class _PeakedCritic(torch.nn.Module):
    """Q = height - |a - peak|^2: a critic that knows one best action, whatever the state."""

    def __init__(self, peak, height=0.0):
        super().__init__()
        self.peak, self.height = torch.tensor(peak, dtype=torch.float32), height

    def forward(self, obs, action):
        return self.height - ((action - self.peak) ** 2).sum(-1, keepdim=True)


def _agent():
    torch.manual_seed(0)
    return DDPG(5, np.array([-1.0, -1.0]), np.array([1.0, 1.0]),
                DDPGConfig(actor_hidden=(8,), critic_hidden=(8,), obs_norm=False), device="cpu")


def test_a_candidate_is_taken_only_where_the_critic_prefers_it_by_more_than_the_margin():
    agent = _agent()
    obs = np.random.default_rng(1).normal(size=(6, 5)).astype(np.float32)
    greedy = agent.act_batch(obs, explore=False)
    far = np.where(greedy[0] > 0, -0.95, 0.95)  # far from every greedy action: each candidate near it gains ~2+
    agent.critic = _PeakedCritic(far)
    search = CriticSearchPolicy(agent, candidates=256, margin=0.3)
    acted = search.batch(obs)
    assert not np.allclose(acted, greedy)
    q = lambda a: -((a - far) ** 2).sum(-1)
    assert (q(acted) > q(greedy) + 0.3).all()
    # The chosen action is one of the state's own candidates, the best of them.
    for row, action in zip(obs, acted):
        candidates = search._candidates(row[None])[0].astype(np.float32)
        np.testing.assert_array_equal(action, candidates[np.argmax(q(candidates))])
    # A margin no candidate can clear leaves the greedy actor's actions.
    np.testing.assert_array_equal(CriticSearchPolicy(agent, 256, margin=100.0).batch(obs), greedy)


def test_each_state_draws_the_same_candidates_alone_in_a_batch_and_again():
    agent = _agent()
    agent.critic = _PeakedCritic([0.5, -0.5])
    obs = np.random.default_rng(2).normal(size=(5, 5)).astype(np.float32)
    search = CriticSearchPolicy(agent, candidates=32, margin=0.0)
    batched = search.batch(obs)
    np.testing.assert_array_equal(np.stack([search(row) for row in obs]), batched)
    np.testing.assert_array_equal(CriticSearchPolicy(agent, 32, 0.0).batch(obs[::-1].copy()), batched[::-1])
    assert not np.array_equal(search._candidates(obs[:1]), search._candidates(obs[1:2]))


def test_evaluate_names_the_policy_it_acted_with(tmp_path):
    out = tmp_path / "run"
    tiny = ["--actor-hidden", "32", "--critic-hidden", "32", "--batch-size", "32", "--learning-starts", "100",
            "--eval-episodes", "2", "--no-progress", "--num-envs", "1"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    trained = subprocess.run([sys.executable, "-m", "arm_mj.train", "--model", "two_link", "--mode", "torque",
                              "--total-steps", "200", "--eval-every", "200", "--out", str(out), *tiny],
                             env=env, capture_output=True, text=True, timeout=300)
    assert trained.returncode == 0, trained.stderr
    for args, named in (([], "greedy actor"), (["--critic-search", "8"], "critic search: 8 candidates, margin 0.3")):
        path = tmp_path / f"e{len(args)}.json"
        result = subprocess.run([sys.executable, "-m", "arm_mj.evaluate", "--checkpoint", str(out), "--episodes", "2",
                                 "--out", str(path), *args], env=env, capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        assert json.loads(path.read_text())["policy"] == named
    refused = subprocess.run([sys.executable, "-m", "arm_mj.evaluate", "--checkpoint", str(out),
                              "--search-margin", "-1"], env=env, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and "--search-margin" in refused.stderr


def test_the_actor_update_pulls_towards_a_candidate_only_where_the_critic_prefers_it():
    agent = DDPG(5, np.array([-1.0, -1.0]), np.array([1.0, 1.0]),
                 DDPGConfig(actor_hidden=(8,), critic_hidden=(8,), obs_norm=False, search_candidates=64,
                            search_states=4), device="cpu")
    obs = torch.as_tensor(np.random.default_rng(3).normal(size=(6, 5)), dtype=torch.float32)
    action = torch.zeros(6, 2, requires_grad=True)
    peak = torch.tensor([0.9, -0.9])
    agent.critic = _PeakedCritic(peak.tolist())
    actor_q = agent.critic(obs, action)
    pull = agent._search_pull(obs, action, actor_q)
    (grad,) = torch.autograd.grad(pull, action)
    # Only the first search_states rows are searched, and each is pulled towards the peak.
    assert pull.item() > 0 and (grad[4:] == 0).all()
    assert (grad[:4, 0] < 0).all() and (grad[:4, 1] > 0).all()  # descending the loss moves a towards (0.9, -0.9)
    agent.config.search_margin = 100.0  # no candidate is that much better: no pull
    assert agent._search_pull(obs, action, actor_q).item() == 0.0


def test_search_is_on_by_default_and_its_updates_replay_from_a_checkpoint():
    from agents.buffer import ReplayBatch

    rng = np.random.default_rng(0)
    batch = ReplayBatch(rng.normal(size=(64, 5)).astype(np.float32), rng.uniform(-1, 1, (64, 2)).astype(np.float32),
                        rng.normal(size=64).astype(np.float32), rng.normal(size=(64, 5)).astype(np.float32),
                        np.zeros(64, bool), np.zeros(64, bool))
    assert DDPGConfig().search_candidates == 8

    def trained(agent, updates):
        for _ in range(updates):
            agent.update(batch)
        return agent

    cfg = DDPGConfig(actor_hidden=(16,), critic_hidden=(16,), batch_size=64, search_candidates=8, search_states=32,
                     search_margin=0.0)  # an untrained critic prefers no candidate by 0.3
    make = lambda: DDPG(5, np.array([-1.0, -1.0]), np.array([1.0, 1.0]), cfg, device="cpu", seed=1)
    straight = trained(make(), 6)
    resumed = make()
    resumed.load_state_dict(trained(make(), 3).state_dict())
    trained(resumed, 3)
    for a, b in zip(straight.actor.parameters(), resumed.actor.parameters()):
        assert torch.equal(a, b)
    plain = trained(DDPG(5, np.array([-1.0, -1.0]), np.array([1.0, 1.0]),
                         DDPGConfig(actor_hidden=(16,), critic_hidden=(16,), batch_size=64, search_candidates=0),
                         device="cpu", seed=1), 6)
    assert not all(torch.equal(a, b) for a, b in zip(straight.actor.parameters(), plain.actor.parameters()))
