"""Tests for the environment-agnostic DDPG in agents/ (no arm_mj imports)."""
import copy
import io

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import (DDPG, DDPGConfig, ReplayBatch, GaussianNoise, OrnsteinUhlenbeckNoise,
                    ReplayBuffer, make_noise)

OBS_DIM, ACT_DIM = 3, 2
LOW, HIGH = np.array([-1.0, -2.0], np.float32), np.array([1.0, 0.5], np.float32)
# fp32 and one update per step: the tests below check the update's arithmetic exactly.
SMALL = dict(actor_hidden=(32, 16), critic_hidden=(32, 16), batch_size=16, buffer_size=1000, bf16=False,
             updates_per_step=1)


def make_agent(seed=0, **overrides):
    cfg = DDPGConfig(**{**SMALL, **overrides})
    return DDPG(OBS_DIM, LOW, HIGH, cfg, device="cpu", seed=seed)


def random_batch(n=16, seed=123):
    rng = np.random.default_rng(seed)
    return ReplayBatch(
        obs=rng.standard_normal((n, OBS_DIM)).astype(np.float32),
        actions=rng.uniform(LOW, HIGH, (n, ACT_DIM)).astype(np.float32),
        rewards=rng.standard_normal(n).astype(np.float32),
        next_obs=rng.standard_normal((n, OBS_DIM)).astype(np.float32),
        terminated=rng.random(n) < 0.2,
        truncated=rng.random(n) < 0.2,
    )


def roundtrip(state):
    f = io.BytesIO()
    torch.save(state, f)
    f.seek(0)
    return torch.load(f, weights_only=True)


# ------------------------------------------------------------------ config
def test_config_dict_roundtrip_and_unknown_keys():
    cfg = DDPGConfig(gamma=0.9, actor_hidden=[8, 4], noise="ou")
    assert cfg.actor_hidden == (8, 4)
    assert DDPGConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="bogus"):
        DDPGConfig.from_dict({"gamma": 0.9, "bogus": 1})
    with pytest.raises(ValueError):
        DDPGConfig(noise="pink")


def test_config_help_covers_every_field():
    helps = DDPGConfig.field_help()
    names = list(DDPGConfig().to_dict())
    assert list(helps) == names
    assert all(helps[n] for n in names)
    assert "target smoothing" in helps["tau"]
    text = DDPGConfig().describe()
    assert len(text.splitlines()) == len(names)
    assert "tau = 0.01" in text and "# target smoothing" in text


# ---------------------------------------------------------------- networks
def test_actor_respects_bounds_and_uses_buffers():
    agent = make_agent()
    names = dict(agent.actor.named_buffers())
    assert {"action_scale", "action_bias"} <= set(names)
    assert "action_scale" not in dict(agent.actor.named_parameters())
    out = agent.actor(1e3 * torch.randn(256, OBS_DIM))
    assert torch.all(out >= torch.from_numpy(LOW) - 1e-6)
    assert torch.all(out <= torch.from_numpy(HIGH) + 1e-6)
    final = agent.critic.net[-1]
    assert final.weight.abs().max() <= 3e-3 and final.out_features == 1
    assert agent.critic.net[0].in_features == OBS_DIM + ACT_DIM


@pytest.mark.parametrize("norm", ["layer", "batch"])
def test_norm_variants_update_and_act(norm):
    agent = make_agent(norm=norm)
    for _ in range(3):
        info = agent.update(random_batch())
    assert all(np.isfinite(v) for v in info.values())
    assert agent.act(np.zeros(OBS_DIM, np.float32), explore=False).shape == (ACT_DIM,)


# -------------------------------------------------------------------- DDPG
def test_soft_update_formula():
    agent = make_agent()
    agent.update(random_batch())  # make online and target differ
    online = [p.detach().clone() for p in (*agent.actor.parameters(), *agent.critic.parameters())]
    old = [p.detach().clone() for p in (*agent.actor_target.parameters(),
                                         *agent.critic_target.parameters())]
    assert any(not torch.equal(o, t) for o, t in zip(online, old))
    agent.soft_update(0.1)
    new = list(agent.actor_target.parameters()) + list(agent.critic_target.parameters())
    for o, t_old, t_new in zip(online, old, new):
        assert torch.allclose(t_new, 0.9 * t_old + 0.1 * o, rtol=0, atol=1e-7)
    # online networks must not move
    for o, p in zip(online, (*agent.actor.parameters(), *agent.critic.parameters())):
        assert torch.equal(o, p)


def test_update_moves_targets_by_tau():
    agent = make_agent(tau=0.0)
    before = copy.deepcopy(agent.critic_target.state_dict())
    agent.update(random_batch())
    for k, v in agent.critic_target.state_dict().items():
        assert torch.equal(v, before[k])
    agent = make_agent(tau=1.0)  # full copy: targets must equal the updated online nets
    agent.update(random_batch())
    for online, target in ((agent.actor, agent.actor_target), (agent.critic, agent.critic_target)):
        for p, q in zip(online.parameters(), target.parameters()):
            assert torch.equal(p, q)


def test_td_target_terminated_vs_truncated():
    agent = make_agent(gamma=0.9)
    batch = random_batch(4)
    batch = batch._replace(rewards=np.array([1.0, -2.0, 0.5, 3.0], np.float32))
    batch = batch._replace(terminated=np.array([1, 0, 0, 1], bool))
    batch = batch._replace(truncated=np.array([0, 1, 0, 1], bool))
    # make Q' clearly nonzero so bootstrapping is visible
    with torch.no_grad():
        agent.critic_target.net[-1].bias.fill_(5.0)
    y = agent.td_target(batch)
    with torch.no_grad():
        s2 = torch.from_numpy(batch.next_obs)
        q_next = agent.critic_target(s2, agent.actor_target(s2)).view(-1)
    assert q_next.abs().min() > 1.0
    r = torch.from_numpy(batch.rewards)
    assert y[0] == r[0] and y[3] == r[3]  # terminated (also when truncated): exactly r
    assert torch.allclose(y[1], r[1] + 0.9 * q_next[1])  # truncated only: bootstraps
    assert torch.allclose(y[2], r[2] + 0.9 * q_next[2])


def test_update_returns_losses_and_actor_loss_is_minus_q():
    agent = make_agent(obs_norm=False)  # the raw formula; normalisation is tested on its own
    batch = random_batch()
    with torch.no_grad():
        s = torch.from_numpy(batch.obs)
        expected_actor = -agent.critic(s, agent.actor(s)).mean().item()
        q = agent.critic(s, torch.from_numpy(batch.actions)).view(-1)
        expected_critic = ((q - agent.td_target(batch)) ** 2).mean().item()
    info = agent.update(batch)
    assert set(info) == {"critic_loss", "actor_loss", "q_mean"}
    assert info["critic_loss"] == pytest.approx(expected_critic, rel=1e-5)
    # actor loss is computed after the critic step, so only close, not equal
    assert info["actor_loss"] == pytest.approx(expected_actor, abs=0.05)
    assert info["q_mean"] == pytest.approx(q.mean().item(), rel=1e-5, abs=1e-7)


def test_policy_delay_skips_actor_updates():
    agent = make_agent(policy_delay=3)
    batch = random_batch()
    actor0 = [p.detach().clone() for p in agent.actor.parameters()]
    agent.update(batch)  # update 0: actor steps
    actor1 = [p.detach().clone() for p in agent.actor.parameters()]
    assert any(not torch.equal(a, b) for a, b in zip(actor0, actor1))
    agent.update(batch)
    agent.update(batch)  # updates 1, 2: actor frozen
    assert all(torch.equal(a, b) for a, b in zip(actor1, agent.actor.parameters()))
    agent.update(batch)  # update 3: steps again
    assert any(not torch.equal(a, b) for a, b in zip(actor1, agent.actor.parameters()))


def _losses(seed, n=20):
    agent = make_agent(seed=seed)
    buf = ReplayBuffer(200, OBS_DIM, ACT_DIM, seed=7)
    data = random_batch(200, seed=99)
    for i in range(200):
        buf.add(*(getattr(data, k)[i] for k in ("obs", "actions", "rewards", "next_obs",
                                       "terminated", "truncated")))
    out = []
    for _ in range(n):
        info = agent.update(buf.sample(16))
        out.append((info["critic_loss"], info["actor_loss"]))
    return out


def test_same_seed_same_losses_different_seed_different():
    torch.manual_seed(1)
    a = _losses(seed=0)
    torch.manual_seed(2)  # the global torch RNG must not matter
    b = _losses(seed=0)
    c = _losses(seed=1)
    assert a == b
    assert a != c


def test_constructor_leaves_global_torch_rng_alone():
    torch.manual_seed(5)
    expected = torch.rand(3)
    torch.manual_seed(5)
    make_agent(seed=0)
    assert torch.equal(torch.rand(3), expected)


def test_act_bounds_noise_and_random_action():
    agent = make_agent(noise_sigma=5.0)  # huge noise: clipping must hold
    obs = np.zeros(OBS_DIM, np.float32)
    greedy = agent.act(obs, explore=False)
    assert greedy.shape == (ACT_DIM,) and greedy.dtype == np.float32
    np.testing.assert_array_equal(greedy, agent.act(obs, explore=False))
    noisy = np.stack([agent.act(obs, explore=True) for _ in range(200)])
    assert np.all(noisy >= LOW) and np.all(noisy <= HIGH)
    assert noisy.std(axis=0).min() > 0.1
    rand = np.stack([agent.random_action() for _ in range(500)])
    assert np.all(rand >= LOW) and np.all(rand <= HIGH)
    np.testing.assert_allclose(rand.mean(axis=0), (LOW + HIGH) / 2, atol=0.15)
    a2 = make_agent()
    np.testing.assert_array_equal(make_agent().random_action(), a2.random_action())


def test_checkpoint_roundtrip_weights_only():
    agent = make_agent(noise="ou")
    for _ in range(5):
        agent.update(random_batch())
    obs = np.ones(OBS_DIM, np.float32)
    agent.act(obs, explore=True)  # advance noise state
    state = roundtrip(agent.state_dict())

    restored = make_agent(seed=42, noise="ou")  # different seed: everything must come from state
    restored.load_state_dict(state)
    assert restored.num_updates == agent.num_updates == 5
    for _ in range(3):
        np.testing.assert_array_equal(agent.act(obs, explore=False), restored.act(obs, explore=False))
        np.testing.assert_array_equal(agent.act(obs, explore=True), restored.act(obs, explore=True))
        np.testing.assert_array_equal(agent.random_action(), restored.random_action())
    # optimiser state restored too: the next update gives identical losses
    batch = random_batch(seed=5)
    assert agent.update(batch) == restored.update(batch)
    np.testing.assert_array_equal(agent.act(obs, explore=False), restored.act(obs, explore=False))


# ------------------------------------------------------------------ buffer
def _fill(buf, n, start=0):
    for i in range(start, start + n):
        buf.add(np.full(OBS_DIM, i), np.full(ACT_DIM, i), float(i), np.full(OBS_DIM, i + 0.5),
                i % 3 == 0, i % 5 == 0)


def test_buffer_wraparound_and_separate_flags():
    buf = ReplayBuffer(10, OBS_DIM, ACT_DIM, seed=0)
    _fill(buf, 4)
    assert len(buf) == 4 and buf.pos == 4
    _fill(buf, 9, start=4)  # 13 transitions into 10 slots
    assert len(buf) == 10 and buf.pos == 3
    # slots 0..2 were overwritten by transitions 10..12
    np.testing.assert_array_equal(buf.rewards, [10, 11, 12, 3, 4, 5, 6, 7, 8, 9])
    np.testing.assert_array_equal(buf.terminated, [r % 3 == 0 for r in buf.rewards])
    np.testing.assert_array_equal(buf.truncated, [r % 5 == 0 for r in buf.rewards])
    assert buf.terminated.dtype == bool and buf.truncated.dtype == bool
    assert buf.obs.dtype == np.float32 and buf.rewards.dtype == np.float32
    batch = buf.sample(64)
    assert batch.obs.shape == (64, OBS_DIM) and batch.actions.shape == (64, ACT_DIM)
    np.testing.assert_array_equal(batch.obs[:, 0], batch.rewards)  # rows stay aligned
    np.testing.assert_array_equal(batch.next_obs[:, 0], batch.rewards + 0.5)
    np.testing.assert_array_equal(batch.terminated, batch.rewards % 3 == 0)
    np.testing.assert_array_equal(batch.truncated, batch.rewards % 5 == 0)


def test_buffer_sampling_seeded_and_independent_of_global_rng():
    a, b = ReplayBuffer(50, OBS_DIM, ACT_DIM, seed=3), ReplayBuffer(50, OBS_DIM, ACT_DIM, seed=3)
    _fill(a, 30)
    _fill(b, 30)
    np.random.seed(0)
    sa = a.sample(8)
    np.random.seed(1)
    sb = b.sample(8)
    for x, y in zip(sa, sb):
        np.testing.assert_array_equal(x, y)
    c = ReplayBuffer(50, OBS_DIM, ACT_DIM, seed=4)
    _fill(c, 30)
    assert not np.array_equal(c.sample(8).rewards, a.sample(8).rewards)


def test_buffer_state_dict_roundtrip():
    buf = ReplayBuffer(20, OBS_DIM, ACT_DIM, seed=11)
    _fill(buf, 13)
    buf.sample(5)
    state = roundtrip(buf.state_dict())
    assert state["rewards"].shape[0] == 13  # only the filled part is stored
    new = ReplayBuffer(20, OBS_DIM, ACT_DIM, seed=999)
    new.load_state_dict(state)
    assert len(new) == 13 and new.pos == buf.pos
    for _ in range(3):
        s1, s2 = buf.sample(7), new.sample(7)
        for x, y in zip(s1, s2):
            np.testing.assert_array_equal(x, y)
    _fill(buf, 10, start=13)  # wrap-around continues at the same position
    _fill(new, 10, start=13)
    np.testing.assert_array_equal(buf.rewards, new.rewards)


# ------------------------------------------------------------------- noise
def test_ou_reset_zeroes_state_and_is_correlated():
    ou = OrnsteinUhlenbeckNoise(4, sigma=0.3, theta=0.15, seed=0)
    xs = np.stack([ou() for _ in range(500)])
    assert np.abs(ou.state).sum() > 0
    lag1 = np.mean([np.corrcoef(xs[:-1, i], xs[1:, i])[0, 1] for i in range(4)])
    assert lag1 > 0.7  # OU is temporally correlated, unlike Gaussian noise
    ou.reset()
    np.testing.assert_array_equal(ou.state, np.zeros(4))


@pytest.mark.parametrize("cls", [GaussianNoise, OrnsteinUhlenbeckNoise])
def test_noise_decay_and_reproducibility(cls):
    n = cls(3, sigma=0.4, seed=1, decay_steps=100, sigma_final=0.1)
    assert n.sigma == pytest.approx(0.4)
    for _ in range(50):
        n()
    assert n.sigma == pytest.approx(0.25)
    for _ in range(200):
        n()
    assert n.sigma == pytest.approx(0.1)
    no_decay = cls(3, sigma=0.4, seed=1)
    for _ in range(50):
        no_decay()
    assert no_decay.sigma == pytest.approx(0.4)

    a, b = cls(3, sigma=0.2, seed=5), cls(3, sigma=0.2, seed=5)
    np.testing.assert_array_equal(np.stack([a() for _ in range(10)]),
                                  np.stack([b() for _ in range(10)]))
    assert not np.array_equal(cls(3, sigma=0.2, seed=6)(), cls(3, sigma=0.2, seed=5)())
    state = roundtrip(a.state_dict())
    c = cls(3, sigma=0.2, seed=123)
    c.load_state_dict(state)
    np.testing.assert_array_equal(np.stack([a() for _ in range(5)]),
                                  np.stack([c() for _ in range(5)]))


def test_gaussian_noise_scale():
    g = GaussianNoise(2, sigma=0.3, seed=0)
    xs = np.stack([g() for _ in range(5000)])
    np.testing.assert_allclose(xs.std(axis=0), 0.3, rtol=0.05)


def test_make_noise_factory():
    assert isinstance(make_noise(DDPGConfig(noise="gaussian"), 2, 0), GaussianNoise)
    ou = make_noise(DDPGConfig(noise="ou", ou_theta=0.3), 2, 0)
    assert isinstance(ou, OrnsteinUhlenbeckNoise) and ou.theta == 0.3
    zero = make_noise(DDPGConfig(noise="none"), 2, 0)
    zero.reset()
    np.testing.assert_array_equal(zero(), np.zeros(2))
    assert zero.sigma == 0.0
    zero.load_state_dict(roundtrip(zero.state_dict()))


# ---------------------------------------------------------------- learning
class Reach1D(gym.Env):
    """x += 0.1 * a towards a random goal g; reward -|x - g|; 30 steps, time limit only."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.g = self.np_random.uniform(-1, 1, 2)
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        return np.array([self.x, self.g], np.float32)

    def step(self, action):
        self.x = float(np.clip(self.x + 0.1 * np.clip(action[0], -1, 1), -1, 1))
        self.t += 1
        return self._obs(), -abs(self.x - self.g), False, self.t >= 30, {}


def train_reach(steps=3000, seed=0):
    env = Reach1D()
    obs_dim = env.observation_space.shape[0]
    act_dim = env.action_space.shape[0]
    cfg = DDPGConfig(actor_hidden=(64, 64), critic_hidden=(64, 64), batch_size=64,
                     learning_starts=500, tau=0.01, gamma=0.9, buffer_size=steps, updates_per_step=1, bf16=False)
    agent = DDPG(obs_dim, env.action_space.low, env.action_space.high, cfg, device="cpu", seed=seed)
    buf = ReplayBuffer(cfg.buffer_size, obs_dim, act_dim, seed=seed)
    obs, _ = env.reset(seed=seed)
    agent.reset_noise()
    for t in range(steps):
        action = agent.random_action() if t < cfg.learning_starts else agent.act(obs, explore=True)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buf.add(obs, action, reward, next_obs, terminated, truncated)
        obs = next_obs
        if terminated or truncated:
            obs, _ = env.reset()
            agent.reset_noise()
        if t >= cfg.learning_starts:
            agent.update(buf.sample(cfg.batch_size))
    return agent


def final_distance(agent, episodes=20):
    env = Reach1D()
    dists = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=10_000 + ep)
        for _ in range(30):
            obs, *_ = env.step(agent.act(obs, explore=False))
        dists.append(abs(obs[0] - obs[1]))
    return float(np.mean(dists))


def test_learns_1d_reach():
    # Measured: trained ~0.003; untrained ~0.5; actor step disabled ~0.52;
    # critic target sign-flipped ~1.27; actor maximising +Q ~1.3.
    untrained = DDPG(2, [-1.0], [1.0], DDPGConfig(actor_hidden=(64, 64), critic_hidden=(64, 64)),
                     device="cpu", seed=0)
    assert final_distance(untrained) > 0.3
    assert final_distance(train_reach()) < 0.1


def test_observation_normaliser_tracks_mean_and_variance():
    from agents.networks import ObsNormalizer

    rng = np.random.default_rng(0)
    data = rng.normal([0.05, -3.0], [0.01, 2.0], size=(4000, 2))
    norm = ObsNormalizer(2)
    for chunk in np.split(data, 16):
        norm.update(torch.from_numpy(chunk))
    np.testing.assert_allclose(norm.mean.numpy(), data.mean(0), rtol=1e-9)
    np.testing.assert_allclose(norm.var.numpy(), data.var(0), rtol=1e-9)
    scaled = norm(torch.from_numpy(data)).numpy()
    np.testing.assert_allclose(scaled.std(0), 1.0, atol=0.01)


def test_bootstrap_terminations_is_the_seeds_unmasked_target():
    agent = make_agent(bootstrap_terminations=True)
    batch = random_batch()
    batch.terminated[:] = True
    masked = make_agent()
    assert not torch.allclose(agent.td_target(batch), masked.td_target(batch))
    batch.terminated[:] = False
    torch.testing.assert_close(agent.td_target(batch), masked.td_target(batch))


def _flat_critic_agent(**overrides):
    """An agent whose critic is Q = 0 everywhere and never trains, so only the penalty moves the actor."""
    agent = make_agent(obs_norm=False, critic_lr=0.0, actor_lr=1e-2, **overrides)
    last = [m for m in agent.critic.modules() if isinstance(m, torch.nn.Linear)][-1]
    actor_out = [m for m in agent.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
        actor_out.bias.fill_(1.0)  # start well off the centre of the action range
    return agent


def test_random_eps_replaces_that_share_of_exploring_actions_with_uniform_ones():
    obs = np.zeros(OBS_DIM, np.float32)
    everywhere = make_agent(random_eps=1.0, noise="none")
    acts = np.array([everywhere.act(obs, explore=True) for _ in range(4000)])
    span = HIGH - LOW
    np.testing.assert_allclose(acts.mean(0), (LOW + HIGH) / 2, atol=0.03 * span.max())
    np.testing.assert_allclose(acts.std(0), span / np.sqrt(12), rtol=0.05)

    quarter = make_agent(random_eps=0.25, random_repeat=0.0, noise="none")
    greedy = quarter.act(obs, explore=False)
    acts = np.array([quarter.act(obs, explore=True) for _ in range(4000)])
    replaced = np.any(acts != greedy, axis=1).mean()
    assert replaced == pytest.approx(0.25, abs=0.03)
    assert np.all(quarter.act(obs, explore=False) == greedy)


def test_actor_learning_rate_decays_linearly_then_stays():
    agent = make_agent(actor_lr=1e-3, actor_lr_final=1e-4, actor_lr_decay_updates=10)
    batch = random_batch()
    seen = []
    for _ in range(15):
        agent.update(batch)
        seen.append(agent.actor_optim.param_groups[0]["lr"])
    # The update that starts at num_updates = k uses the rate for k.
    np.testing.assert_allclose(seen[:11], 1e-3 + np.arange(11) / 10 * (1e-4 - 1e-3), rtol=1e-12)
    assert seen[11:] == [1e-4] * 4
    assert agent.critic_optim.param_groups[0]["lr"] == 1e-3  # the critic keeps its rate
    assert make_agent().actor_lr() == DDPGConfig().actor_lr  # no decay by default


def test_rng_state_roundtrip_for_legacy_random_state():
    from agents.rng import get_rng_state, set_rng_state

    legacy = np.random.RandomState(7)
    legacy.uniform(size=3)
    saved = get_rng_state(legacy)
    assert isinstance(saved["state"]["key"], list)  # plain python: loads with weights_only=True
    expected = legacy.uniform(size=4)
    other = np.random.RandomState(0)
    set_rng_state(other, saved)
    np.testing.assert_array_equal(other.uniform(size=4), expected)


def test_bf16_autocast_keeps_weights_optimiser_state_and_td_target_in_fp32():
    fp32, bf16 = make_agent(seed=3), make_agent(seed=3, bf16=True)
    batch = random_batch(64)
    y32, y16 = fp32.td_target(batch), bf16.td_target(batch)
    assert y16.dtype == torch.float32
    torch.testing.assert_close(y16, y32, atol=0.02, rtol=0.02)  # bf16 keeps ~3 significant digits
    bf16.update(batch)
    assert all(p.dtype == torch.float32 for p in (*bf16.actor.parameters(), *bf16.critic.parameters()))
    for group in (bf16.actor_optim, bf16.critic_optim):
        assert all(v.dtype == torch.float32 for s in group.state.values() for v in s.values() if v.dim() > 0)


def test_batched_acting_gives_one_row_per_env_within_bounds():
    agent = make_agent(random_eps=0.5)
    obs = np.random.default_rng(0).standard_normal((7, OBS_DIM)).astype(np.float32)
    greedy = agent.act_batch(obs, explore=False)
    assert greedy.shape == (7, ACT_DIM) and greedy.dtype == np.float32
    for i in range(7):  # the batched forward is the single one, row by row
        np.testing.assert_allclose(greedy[i], agent.act(obs[i], explore=False), atol=1e-6)
    noisy = agent.act_batch(obs, explore=True)
    assert np.all(noisy >= LOW) and np.all(noisy <= HIGH) and not np.allclose(noisy, greedy)
    assert agent.random_actions(5).shape == (5, ACT_DIM)


def test_buffer_add_batch_equals_adding_one_by_one():
    a, b = ReplayBuffer(10, OBS_DIM, ACT_DIM, seed=0), ReplayBuffer(10, OBS_DIM, ACT_DIM, seed=0)
    rng = np.random.default_rng(1)
    for _ in range(3):  # 12 rows into 10: the batch wraps around
        rows = (rng.standard_normal((4, OBS_DIM)), rng.uniform(-1, 1, (4, ACT_DIM)), rng.standard_normal(4),
                rng.standard_normal((4, OBS_DIM)), rng.random(4) < 0.5, rng.random(4) < 0.5)
        a.add_batch(*rows)
        for i in range(4):
            b.add(*(r[i] for r in rows))
    assert (a.pos, a.size) == (b.pos, b.size) == (2, 10)
    for x, y in zip(a.sample(6), b.sample(6)):
        np.testing.assert_array_equal(x, y)


def _reference_n_step(ids, done, term, n, gamma, newest, stride):
    """Walk each row's env forward by hand: rewards are id + 1, next_obs[:, 0] is id + 0.5."""
    out = []
    for i in ids:
        ret, last, steps = i + 1.0, i, 1
        for k in range(1, n):
            nxt = i + k * stride
            if done[last] or nxt > newest:
                break
            ret += gamma**k * (nxt + 1.0)
            last, steps = nxt, steps + 1
        out.append((ret, last + 0.5, term[last], gamma**steps))
    return out


@pytest.mark.parametrize("stride, capacity", [(1, 9), (2, 7), (3, 12)])
def test_n_step_sampling_sums_the_same_env_s_rewards_and_stops_at_episode_ends(stride, capacity):
    gamma, n, steps = 0.9, 3, 6
    buf = ReplayBuffer(capacity, OBS_DIM, ACT_DIM, seed=1, stride=stride)
    total = steps * stride
    ids = np.arange(total)
    term = (ids // stride == 2) & (ids % stride == 0)  # env 0 ends at step 2
    trunc = (ids // stride == 3) & (ids % stride == stride - 1)  # the last env is cut at step 3
    for s in range(steps):
        rows = ids[s * stride:(s + 1) * stride]
        obs = np.zeros((stride, OBS_DIM), np.float32)
        obs[:, 0] = rows
        buf.add_batch(obs, np.zeros((stride, ACT_DIM)), rows + 1.0, obs + 0.5, term[rows], trunc[rows])
    batch = buf.sample(256, n_step=n, gamma=gamma)
    sampled = batch.obs[:, 0].astype(int)
    assert sampled.min() >= total - capacity  # only rows still in the buffer
    ref = _reference_n_step(sampled, term | trunc, term, n, gamma, total - 1, stride)
    np.testing.assert_allclose(batch.rewards, [r[0] for r in ref], rtol=1e-6)
    np.testing.assert_array_equal(batch.next_obs[:, 0], [r[1] for r in ref])
    np.testing.assert_array_equal(batch.terminated, [r[2] for r in ref])
    np.testing.assert_allclose(batch.discounts, [r[3] for r in ref], rtol=1e-6)
    assert {3} <= set(np.round(np.log(batch.discounts) / np.log(gamma)).astype(int))  # full 3-step rows occur
    # one step: the stored rows as they are, and no discounts (the agent uses gamma)
    one = buf.sample(64)
    assert one.discounts is None
    np.testing.assert_array_equal(one.rewards, one.obs[:, 0] + 1.0)


def test_td_target_bootstraps_with_the_batch_s_discounts():
    agent = make_agent(gamma=0.9, obs_norm=False)
    batch = random_batch(4)._replace(terminated=np.zeros(4, bool),
                                     discounts=np.array([0.9, 0.81, 0.729, 0.729], np.float32))
    with torch.no_grad():
        agent.critic_target.net[-1].bias.fill_(5.0)
        s2 = torch.from_numpy(batch.next_obs)
        q_next = agent.critic_target(s2, agent.actor_target(s2)).view(-1)
    y = agent.td_target(batch)
    expected = torch.from_numpy(batch.rewards) + torch.from_numpy(batch.discounts) * q_next
    assert torch.allclose(y, expected)
    assert not torch.allclose(y, agent.td_target(batch._replace(discounts=None)))


def test_the_actor_step_adds_no_gradient_to_the_critic():
    agent = make_agent(policy_delay=1, obs_norm=False)
    twin = copy.deepcopy(agent)
    batch = random_batch()
    b = twin._to_tensors(batch)
    loss = torch.nn.functional.mse_loss(twin.critic(b.obs, b.actions).view(-1), twin.td_target(batch))
    loss.backward()
    agent.update(batch)  # critic step, then actor step; the critic's .grad is the critic loss's alone
    for mine, expected in zip(agent.critic.parameters(), twin.critic.parameters()):
        assert torch.allclose(mine.grad, expected.grad, atol=1e-7)
    assert all(p.requires_grad for p in agent.critic.parameters())


def test_a_stored_config_without_a_newer_field_matches_its_default():
    from arm_mj.run.loop import config_changes

    stored = DDPGConfig().to_dict()
    del stored["policy_delay"]  # as if written before the field existed
    assert config_changes(stored, DDPGConfig().to_dict()) == []
    assert config_changes(stored, DDPGConfig(policy_delay=2).to_dict()) == ["policy_delay"]


def test_a_stored_penalty_without_a_knee_was_written_with_the_knee_at_2():
    from arm_mj.run.loop import config_changes

    old = DDPGConfig(saturation_l2=0.0).to_dict()
    del old["saturation_knee"]  # written before the field existed
    assert DDPGConfig.from_dict(old).saturation_knee == 4.0  # the penalty off: the knee does nothing
    assert config_changes(old, DDPGConfig(saturation_l2=0.0).to_dict()) == []
    penalised = {**old, "saturation_l2": 1.0}  # a penalty from when its knee was fixed at 2
    assert DDPGConfig.from_dict(penalised).saturation_knee == 2.0
    assert config_changes(penalised, DDPGConfig(saturation_l2=1.0, saturation_knee=2.0).to_dict()) == []
    assert config_changes(penalised, DDPGConfig(saturation_l2=1.0).to_dict()) == ["saturation_knee"]
    assert DDPGConfig.from_dict({**penalised, "saturation_knee": 4.0}).saturation_knee == 4.0


def test_a_stored_config_with_a_removed_switch_loads_only_where_it_was_off():
    stored = DDPGConfig().to_dict()
    assert DDPGConfig.from_dict({**stored, "action_l2": 0.0, "chain_angles": 0}) == DDPGConfig()
    with pytest.raises(ValueError, match="written with chain_angles, a research switch"):
        DDPGConfig.from_dict({**stored, "chain_angles": 3})


def test_a_stored_config_without_an_addition_had_it_off():
    from agents.config import ADDITIONS

    stored = DDPGConfig(**ADDITIONS).to_dict()
    for name in ADDITIONS:
        del stored[name]  # written before the additions existed
    assert DDPGConfig.from_dict(stored) == DDPGConfig(**ADDITIONS)
    assert DDPGConfig.from_dict(DDPGConfig().to_dict()) == DDPGConfig()  # a stored field is kept as it is
    assert DDPGConfig(**ADDITIONS) != DDPGConfig()


def test_twin_critic_target_is_the_smaller_target_value_and_both_critics_learn():
    plain, twin = make_agent(seed=3), make_agent(seed=3, twin_critic=True)
    # The option adds a critic and leaves the seed's actor and first critic as they were.
    for a, b in ((plain.actor, twin.actor), (plain.critic, twin.critic)):
        for p, q in zip(a.parameters(), b.parameters()):
            assert torch.equal(p, q)
    assert plain.critic2 is None and twin.critic2 is not None
    batch = random_batch(8)
    with torch.no_grad():
        twin.critic_target.net[-1].bias.fill_(2.0)
        twin.critic2_target.net[-1].bias.fill_(-1.0)  # the second is clearly the smaller
        s2 = torch.from_numpy(batch.next_obs)
        a2 = twin.actor_target(s2)
        q1 = twin.critic_target(s2, a2).view(-1)
        q2 = twin.critic2_target(s2, a2).view(-1)
    assert torch.all(q2 < q1)
    expected = (torch.from_numpy(batch.rewards)
                + 0.9 * (1 - torch.from_numpy(batch.terminated).float()) * torch.minimum(q1, q2))
    torch.testing.assert_close(twin.td_target(batch), expected)

    before = [copy.deepcopy(c.state_dict()) for c in (twin.critic, twin.critic2)]
    twin.update(batch)
    for old, critic in zip(before, (twin.critic, twin.critic2)):
        assert any(not torch.equal(v, critic.state_dict()[k]) for k, v in old.items())


def test_twin_critic_checkpoint_roundtrip_gives_the_same_next_update():
    agent = make_agent(twin_critic=True)
    for i in range(4):
        agent.update(random_batch(seed=i))
    state = roundtrip(agent.state_dict())
    assert {"critic2", "critic2_target"} <= set(state)
    restored = make_agent(seed=9, twin_critic=True)
    restored.load_state_dict(state)
    batch = random_batch(seed=11)
    assert agent.update(batch) == restored.update(batch)
    assert "critic2" not in make_agent().state_dict()


# ------------------------------------------- fused linear + ReLU (CPU bf16)
from agents import fused  # noqa: E402
from agents.networks import MLP, mlp  # noqa: E402

needs_fused = pytest.mark.skipif(not fused.AVAILABLE, reason="no oneDNN bf16 linear on this CPU")


def _updates(fuse: bool, hidden, batch_size: int, n_updates: int, monkeypatch) -> dict:
    monkeypatch.setattr(MLP, "fuse_cpu_bf16", fuse)
    cfg = DDPGConfig(actor_hidden=hidden, critic_hidden=hidden, batch_size=batch_size, bf16=True)
    agent = DDPG(OBS_DIM, LOW, HIGH, cfg, device="cpu", seed=4)
    for i in range(n_updates):
        agent.update(random_batch(batch_size, seed=i))
    return agent.state_dict()


@needs_fused
@pytest.mark.parametrize("hidden, batch_size", [((512, 64), 4096), ((32, 16), 16), ((64, 64, 32), 256)])
def test_fused_update_is_bit_identical_to_the_unfused_layers(hidden, batch_size, monkeypatch):
    calls = []
    real = fused.linear_bf16
    monkeypatch.setattr(fused, "linear_bf16", lambda *a, **k: calls.append(1) or real(*a, **k))
    fast = _updates(True, hidden, batch_size, 8, monkeypatch)
    assert calls, "the bf16 update did not take the fused path"
    calls.clear()
    plain = _updates(False, hidden, batch_size, 8, monkeypatch)
    assert not calls
    for net in ("actor", "critic", "actor_target", "critic_target"):
        for key, value in plain[net].items():
            assert torch.equal(fast[net][key], value), f"{net}.{key} differs"
    for optim in ("actor_optim", "critic_optim"):
        for slot, state in plain[optim]["state"].items():
            for key, value in state.items():
                assert torch.equal(fast[optim]["state"][slot][key], value), f"{optim} {slot}.{key} differs"


@needs_fused
def test_fused_forward_and_input_gradient_match_autocast(monkeypatch):
    calls = []
    real = fused.linear_bf16
    monkeypatch.setattr(fused, "linear_bf16", lambda *a, **k: calls.append(1) or real(*a, **k))
    torch.manual_seed(0)
    net = mlp(5, (64, 32), 3)
    x = torch.randn(128, 5, requires_grad=True)
    outs, grads = [], []
    for fuse in (True, False):
        net.fuse_cpu_bf16 = fuse
        with torch.autocast("cpu", dtype=torch.bfloat16):
            y = net(x)
        assert y.dtype == torch.bfloat16
        (gx,) = torch.autograd.grad(y.float().pow(2).sum(), x)
        outs.append(y)
        grads.append(gx)
    assert len(calls) == 3  # the first forward fused its three linears, the second none
    assert torch.equal(outs[0], outs[1]) and torch.equal(grads[0], grads[1])


@needs_fused
@pytest.mark.parametrize("norm", ["layer", "batch"])
def test_with_a_norm_layer_the_linears_fuse_and_the_update_stays_bit_identical(norm, monkeypatch):
    calls = []
    real = fused.linear_bf16
    monkeypatch.setattr(fused, "linear_bf16", lambda *a, **k: calls.append(k["relu"]) or real(*a, **k))
    net = mlp(5, (8, 4), 2, norm)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        net(torch.randn(6, 5))
    assert calls == [False, False, False]  # a norm between linear and ReLU is not a post-op of the matmul
    monkeypatch.setattr(fused, "linear_bf16", real)

    def run(fuse):
        monkeypatch.setattr(MLP, "fuse_cpu_bf16", fuse)
        cfg = DDPGConfig(actor_hidden=(64, 32), critic_hidden=(64, 32), batch_size=256, bf16=True, norm=norm)
        agent = DDPG(OBS_DIM, LOW, HIGH, cfg, device="cpu", seed=4)
        for i in range(6):
            agent.update(random_batch(256, seed=i))
        return agent.state_dict()

    fast, plain = run(True), run(False)
    for net_name in ("actor", "critic", "actor_target", "critic_target"):
        for key, value in plain[net_name].items():
            assert torch.equal(fast[net_name][key], value), f"{net_name}.{key} differs"


def _pre_tanh(agent, obs):
    with torch.no_grad():
        return agent.actor.net(torch.from_numpy(obs)).numpy()


@pytest.mark.parametrize("weight, knee", [(0.0, 2.0), (1.0, 2.0), (1.0, 4.0)])
def test_saturation_l2_pulls_only_the_pre_tanh_outputs_past_the_knee_back(weight, knee):
    batch = random_batch()
    agent = _flat_critic_agent(saturation_l2=weight, saturation_knee=knee)
    actor_out = [m for m in agent.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        actor_out.bias.copy_(torch.tensor([6.0, 0.5][:ACT_DIM]))  # one output saturated, one in range
    before = _pre_tanh(agent, batch.obs)
    info = agent.update(batch)
    over = np.clip(np.abs(before) - knee, 0.0, None)
    # Q is identically 0, so the actor loss is the penalty alone, on the pre-step actor.
    assert info["actor_loss"] == pytest.approx(weight * float(np.mean(over ** 2)), rel=1e-5, abs=1e-12)
    for _ in range(200):
        agent.update(batch)
    after = _pre_tanh(agent, batch.obs)
    if weight == 0.0:
        np.testing.assert_array_equal(after, before)  # a flat critic and no penalty: nothing moves
    else:
        assert np.all(np.abs(after[:, 0]) < np.abs(before[:, 0]))
        assert np.abs(after[:, 0]).max() < knee + 0.5
        # Inside the knee no pull: only the shared hidden layers, moved for output 0, shift output 1.
        assert np.abs(after[:, 1] - before[:, 1]).max() < 0.02 * np.abs(after[:, 0] - before[:, 0]).min()
