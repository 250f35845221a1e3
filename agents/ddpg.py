"""DDPG (Lillicrap et al., 2016): deterministic actor, Q critic, soft target networks."""
from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F

from .buffer import ReplayBatch
from .config import DDPGConfig
from .networks import Actor, Critic, ObsNormalizer
from .noise import HeldUniform, make_noise
from .rng import get_rng_state, set_rng_state


def bf16_is_fast(device: torch.device) -> bool:
    """Whether bf16 matrix products beat fp32 on `device`: a CUDA GPU with bf16 support, or a
    CPU with AMX (a bf16 matmul of our layer shapes ran 3-6x the fp32 rate on one) or AVX512-BF16."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    if device.type != "cpu":
        return False
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line for line in f if line.startswith("flags")), "").split()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def uses_bf16(config: DDPGConfig, device: torch.device) -> bool:
    """Whether a learner with `config` on `device` runs its matrix products in bf16: the
    config's choice, or where it leaves it open (None), whether the device has bf16 units."""
    return bf16_is_fast(device) if config.bf16 is None else config.bf16


def precision_name(bf16: bool) -> str:
    """What a learner's matrix products run in, as logs and notes name it."""
    return "bf16" if bf16 else "fp32"


def resolve_device(device=None) -> torch.device:
    """The device a learner given `device` runs on: None is cuda where torch sees one, else cpu."""
    if device is None:
        device = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(device)


class DDPG:
    def __init__(self, obs_dim: int, action_low, action_high,
                 config: DDPGConfig | None = None, device=None, seed: int = 0):
        self.config = cfg = config if config is not None else DDPGConfig()
        self.device = resolve_device(device)
        self.action_low = np.asarray(action_low, dtype=np.float32).reshape(-1)
        self.action_high = np.asarray(action_high, dtype=np.float32).reshape(-1)
        self.act_dim = self.action_low.size
        self.obs_dim = int(obs_dim)
        net_in = self.obs_dim

        # Weights are drawn from a private seed inside fork_rng, so the same seed
        # gives the same networks without disturbing the caller's global torch RNG.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.actor = Actor(net_in, self.action_low, self.action_high,
                               cfg.actor_hidden, cfg.norm)
            self.critic = Critic(net_in, self.act_dim, cfg.critic_hidden, cfg.norm)
            # Drawn after the first two, so a seed's actor and critic do not depend on the option.
            self.critic2 = Critic(net_in, self.act_dim, cfg.critic_hidden, cfg.norm) if cfg.twin_critic else None
        # Identity until enabled: with obs_norm off the statistics never move from (0, 1)
        # and the clip at 5 std is far outside normalised observations.
        self.obs_norm = ObsNormalizer(obs_dim).to(self.device)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        self.critic2_target = copy.deepcopy(self.critic2)
        for online, target in self._target_pairs():
            online.to(self.device)
            target.to(self.device)
            # Targets only ever run inference; eval mode makes batch norm use the
            # (soft-updated) running statistics instead of the current batch.
            target.eval()
            target.requires_grad_(False)

        self.actor_optim = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        # Weight decay on the critic only, as in the DDPG paper. Adam is per parameter, so one
        # optimiser over both twin critics steps each as its own optimiser would.
        self.critic_optim = torch.optim.Adam(self._critic_parameters(), lr=cfg.critic_lr,
                                             weight_decay=cfg.weight_decay)

        self.bf16 = uses_bf16(cfg, self.device)
        noise_seed, rng_seed = np.random.SeedSequence(seed).spawn(2)
        self.noise = make_noise(cfg, self.act_dim, noise_seed)
        self.rng = np.random.default_rng(rng_seed)
        self.held_uniform = HeldUniform(cfg.random_repeat, cfg.random_repeat_max) if cfg.random_repeat > 0 else None
        self.num_updates = 0
        self._last_actor_loss = float("nan")

    def _critics(self) -> list:
        return [self.critic] if self.critic2 is None else [self.critic, self.critic2]

    def _critic_parameters(self) -> list:
        return [p for critic in self._critics() for p in critic.parameters()]

    def _target_pairs(self) -> list:
        pairs = [(self.actor, self.actor_target), (self.critic, self.critic_target)]
        if self.critic2 is not None:
            pairs.append((self.critic2, self.critic2_target))
        return pairs

    # ----------------------------------------------------------------- acting
    def random_action(self) -> np.ndarray:
        return self.rng.uniform(self.action_low, self.action_high).astype(np.float32)

    def random_actions(self, n: int) -> np.ndarray:
        """(n, act_dim) uniform actions, one row per env of a batch."""
        return self.rng.uniform(self.action_low, self.action_high, size=(n, self.act_dim)).astype(np.float32)

    @torch.no_grad()
    def act_batch(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """(n, act_dim) actions for (n, obs_dim) observations: one actor forward for a batch of envs."""
        obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        was_training = self.actor.training
        self.actor.eval()
        action = self.actor(self._norm(obs_t)).cpu().numpy()
        self.actor.train(was_training)
        if explore:
            n = action.shape[0]
            half_range = (self.action_high - self.action_low) / 2.0
            action = action + self.noise.batch(n) * half_range
            eps = self.config.random_eps
            if eps > 0:
                uniform = self.rng.random(n) < eps
                if self.held_uniform is not None:
                    action = self.held_uniform.apply(action, uniform, self.random_actions, self.rng)
                else:
                    action[uniform] = self.random_actions(int(uniform.sum()))
        return np.clip(action, self.action_low, self.action_high).astype(np.float32)

    @torch.no_grad()
    def act(self, obs, explore: bool) -> np.ndarray:
        obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        # Single observations would break batch norm in train mode.
        was_training = self.actor.training
        self.actor.eval()
        action = self.actor(self._norm(obs_t.unsqueeze(0)))[0].cpu().numpy()
        self.actor.train(was_training)
        if explore:
            half_range = (self.action_high - self.action_low) / 2.0
            action = action + self.noise() * half_range
            # Gaussian noise around a saturated action never tries the other side,
            # e.g. unfolding a joint that presses on its limit; uniform actions do.
            eps = self.config.random_eps
            if eps > 0 and self.held_uniform is not None:
                start = np.array([self.rng.random() < eps])
                action = self.held_uniform.apply(action[None], start, self.random_actions, self.rng)[0]
            elif eps > 0 and self.rng.random() < eps:
                return self.random_action()
        return np.clip(action, self.action_low, self.action_high).astype(np.float32)

    def reset_noise(self, envs: np.ndarray | None = None) -> None:
        """Call at the start of every episode (matters for OU noise); `envs`: the rows of
        a batch whose episodes start (None: all)."""
        self.noise.reset(envs)
        if self.held_uniform is not None:
            self.held_uniform.end(envs)

    # --------------------------------------------------------------- learning
    def _to_tensors(self, batch: ReplayBatch) -> ReplayBatch:
        # as_tensor is a no-op for tensors already on the device.
        return ReplayBatch(*(None if v is None else torch.as_tensor(v, device=self.device).float() for v in batch))

    def _autocast(self):
        """bf16 matrix products where the config asks (the CPU's AMX units, a GPU's tensor
        cores); weights, optimiser state, losses and the TD target stay fp32."""
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16)

    def _norm(self, obs: torch.Tensor) -> torch.Tensor:
        """The networks' input from raw observations: standardised where obs_norm is on."""
        return self.obs_norm(obs) if self.config.obs_norm else obs

    @torch.no_grad()
    def td_target(self, batch: ReplayBatch) -> torch.Tensor:
        """y = r + gamma * (1 - terminated) * Q'(s', mu'(s')), shape (B,); gamma ** n for an n-step
        return (the batch's discounts).

        Only terminations cut the bootstrap: a time-limit truncation is not a
        property of the state, so the value beyond it still counts.
        """
        b = self._to_tensors(batch)
        next_obs = self._norm(b.next_obs)
        with self._autocast():
            next_action = self.actor_target(next_obs)
            next_q = self.critic_target(next_obs, next_action).view(-1).float()
            if self.critic2_target is not None:
                next_q = torch.minimum(next_q, self.critic2_target(next_obs, next_action).view(-1).float())
        not_done = 1.0 - b.terminated.view(-1)
        if self.config.bootstrap_terminations:
            not_done = torch.ones_like(not_done)
        discount = self.config.gamma if b.discounts is None else b.discounts.view(-1)
        return b.rewards.view(-1) + discount * not_done * next_q

    def update(self, batch: ReplayBatch) -> dict[str, float]:
        cfg = self.config
        b = self._to_tensors(batch)
        if cfg.obs_norm:
            self.obs_norm.update(b.obs)

        target = self.td_target(b)
        obs = self._norm(b.obs)
        with self._autocast():
            qs = [critic(obs, b.actions).view(-1).float() for critic in self._critics()]
        q = qs[0]
        critic_loss = F.mse_loss(q, target)
        for q2 in qs[1:]:  # the twin critic, if any, learns the same target
            critic_loss = critic_loss + F.mse_loss(q2, target)
        self.critic_optim.zero_grad(set_to_none=True)
        critic_loss.backward()
        if cfg.grad_clip > 0:
            for critic in self._critics():
                torch.nn.utils.clip_grad_norm_(critic.parameters(), cfg.grad_clip)
        self.critic_optim.step()

        if self.num_updates % cfg.policy_delay == 0:
            self.actor_step(obs)
            self.soft_update(cfg.tau)
        self.num_updates += 1

        return {"critic_loss": critic_loss.item(),
                "actor_loss": self._last_actor_loss,
                "q_mean": q.mean().item()}

    def actor_step(self, obs: torch.Tensor, lr: float | None = None) -> float:
        """One Adam step of the actor on normalised states `obs` (B, obs_dim), at `lr` (None: the
        rate of the config's schedule, `actor_lr`); returns its loss. The critic is left as it is.

        The loss is DDPG's -Q(s, mu(s)) with the penalties the config sets: tanh saturation and the
        pull toward the critic's pick of search_candidates uniform actions."""
        cfg = self.config
        if lr is not None or cfg.actor_lr_final is not None:
            for group in self.actor_optim.param_groups:
                group["lr"] = self.actor_lr() if lr is None else lr
        # The actor's gradient flows through the critic, but the critic's own weight
        # gradients would be discarded: freezing them skips a third of that backward pass.
        self.critic.requires_grad_(False)
        with self._autocast():
            pre_tanh = self.actor.net(obs)
            action = self.actor.squash(pre_tanh)
            actor_q = self.critic(obs, action).float()
        actor_loss = -actor_q.mean()
        action = action.float()
        if cfg.saturation_l2 > 0:
            over = (pre_tanh.float().abs() - cfg.saturation_knee).clamp(min=0.0)
            actor_loss = actor_loss + cfg.saturation_l2 * over.pow(2).mean()
        if cfg.search_candidates > 0:
            actor_loss = actor_loss + cfg.search_weight * self._search_pull(obs, action, actor_q)
        self.actor_optim.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.critic.requires_grad_(True)
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.grad_clip)
        self.actor_optim.step()
        self._last_actor_loss = actor_loss.item()
        return self._last_actor_loss

    @torch.no_grad()
    def critic_preferred(self, obs: torch.Tensor, base_q: torch.Tensor, candidates: torch.Tensor,
                         margin: float) -> tuple[torch.Tensor, torch.Tensor]:
        """(best, preferred): for each of n normalised states, the candidate action (of its k in
        `candidates`, shape (n, k, m)) the critic values most, and whether it values it more than
        `base_q` (shape (n,)) by over `margin`. Shared by the actor update's search and
        arm_mj.run.policy.CriticSearchPolicy; the caller picks the precision (autocast or not)."""
        n, k, m = candidates.shape
        scores = self.critic(obs.repeat_interleave(k, dim=0), candidates.reshape(n * k, m)).float().view(n, k)
        top, index = scores.max(dim=1)
        return candidates[torch.arange(n, device=obs.device), index], top > base_q.view(-1) + margin

    def _search_pull(self, obs: torch.Tensor, action: torch.Tensor, actor_q: torch.Tensor) -> torch.Tensor:
        """mean over the searched states of |mu(s) - a*|^2, where a* is the best of search_candidates
        uniform actions and the critic values it over search_margin above mu(s); 0 elsewhere. The
        candidates come from the agent's generator, which a checkpoint keeps: a resume draws the same."""
        cfg = self.config
        n, k, m = min(cfg.search_states, obs.shape[0]), cfg.search_candidates, action.shape[1]
        low, high = self.actor.action_bias - self.actor.action_scale, self.actor.action_bias + self.actor.action_scale
        draws = torch.as_tensor(self.rng.random((n * k, m), dtype=np.float32), device=obs.device)
        candidates = (low + (high - low) * draws).view(n, k, m)
        with self._autocast():
            targets, preferred = self.critic_preferred(obs[:n], actor_q[:n].detach(), candidates, cfg.search_margin)
        return (preferred.float() * (action[:n] - targets).pow(2).sum(dim=1)).mean()

    def actor_lr(self) -> float:
        """The actor learning rate for the next update, on the linear decay if one is set.

        A function of num_updates rather than a torch LR scheduler: it holds no state of
        its own, so a resumed run is on the same rate without saving a scheduler."""
        cfg = self.config
        if cfg.actor_lr_final is None:
            return cfg.actor_lr
        if self.num_updates >= cfg.actor_lr_decay_updates:
            return cfg.actor_lr_final
        return cfg.actor_lr + self.num_updates / cfg.actor_lr_decay_updates * (cfg.actor_lr_final - cfg.actor_lr)

    @torch.no_grad()
    def soft_update(self, tau: float) -> None:
        """target = tau * online + (1 - tau) * target, for parameters and float buffers."""
        for online, target in self._target_pairs():
            # Float buffers (batch norm running stats) follow the same rule; integer
            # ones (num_batches_tracked) are bookkeeping and are left alone.
            src = [t for t in (*online.parameters(), *online.buffers()) if t.is_floating_point()]
            dst = [t for t in (*target.parameters(), *target.buffers()) if t.is_floating_point()]
            torch._foreach_lerp_(dst, src, tau)

    # ------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """Tensors and plain python only, so torch.load(weights_only=True) accepts it."""
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_optim": self.actor_optim.state_dict(),
            "critic_optim": self.critic_optim.state_dict(),
            "obs_norm": self.obs_norm.state_dict(),
            "noise": self.noise.state_dict(),
            "rng": get_rng_state(self.rng),
            **({} if self.held_uniform is None else {"held_uniform": self.held_uniform.state_dict()}),
            "num_updates": self.num_updates,
            "last_actor_loss": self._last_actor_loss,
            "config": self.config.to_dict(),
            **({} if self.critic2 is None else {"critic2": self.critic2.state_dict(),
                                                "critic2_target": self.critic2_target.state_dict()}),
        }

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        if self.critic2 is not None:
            self.critic2.load_state_dict(state["critic2"])
            self.critic2_target.load_state_dict(state["critic2_target"])
        self.actor_optim.load_state_dict(state["actor_optim"])
        self.critic_optim.load_state_dict(state["critic_optim"])
        self.obs_norm.load_state_dict(state["obs_norm"])
        self.noise.load_state_dict(state["noise"])
        set_rng_state(self.rng, state["rng"])
        if self.held_uniform is not None and "held_uniform" in state:
            self.held_uniform.load_state_dict(state["held_uniform"])
        self.num_updates = int(state["num_updates"])
        self._last_actor_loss = float(state.get("last_actor_loss", float("nan")))
