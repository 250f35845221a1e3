"""Act, store, learn: the off-policy interaction loop, one environment step at a time.

Shared by the training CLI and the benchmarks so that what they time and what
users train is the same loop. Works on any Gymnasium env with Box spaces.
"""
from __future__ import annotations

import dataclasses


from .buffer import ReplayBuffer
from .ddpg import DDPG
from .rng import get_rng_state


@dataclasses.dataclass
class StepResult:
    reward: float
    terminated: bool
    truncated: bool
    info: dict
    losses: dict | None
    """the last update's losses, None before learning starts"""

    @property
    def episode_over(self) -> bool:
        return self.terminated or self.truncated


class OffPolicyLoop:
    """Uniform random actions for the first `learning_starts` steps, then the
    agent's noisy actions; after each step, `updates_per_step` updates."""

    def __init__(self, env, agent: DDPG, buffer: ReplayBuffer, seed: int | None = None):
        self.env, self.agent, self.buffer = env, agent, buffer
        self.steps = 0
        self.rng_state_at_episode_start = self._rng_state()
        self.obs, _ = env.reset(seed=seed)
        agent.reset_noise()

    def _rng_state(self):
        # The env's generator before a reset: restoring it repeats that episode (exact resume).
        rng = getattr(self.env.unwrapped, "_np_random", None)
        return None if rng is None else get_rng_state(rng)

    def restart_episode(self) -> None:
        """Begin a new episode from the env's current generator (after restoring it on resume)."""
        self.obs, _ = self.env.reset()
        self.agent.reset_noise()

    def step(self) -> StepResult:
        agent, cfg = self.agent, self.agent.config
        if self.steps < cfg.learning_starts:
            action = agent.random_action()
        else:
            action = agent.act(self.obs, explore=True)
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        self.buffer.add(self.obs, action, reward, next_obs, terminated, truncated)
        self.obs = next_obs
        self.steps += 1
        if terminated or truncated:
            self.rng_state_at_episode_start = self._rng_state()
            self.restart_episode()
        losses = None
        if self.steps >= cfg.learning_starts:
            for _ in range(cfg.updates_per_step):
                losses = agent.update(self.buffer.sample(cfg.batch_size))
        return StepResult(float(reward), bool(terminated), bool(truncated), info, losses)
