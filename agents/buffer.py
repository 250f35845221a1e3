"""Fixed-size FIFO replay buffer on preallocated numpy arrays."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from .rng import get_rng_state, set_rng_state

class ReplayBatch(NamedTuple):
    """A sampled minibatch, one row per transition (as SB3's ReplayBufferSamples)."""

    obs: np.ndarray
    """(B, obs_dim) float32"""
    actions: np.ndarray
    """(B, act_dim) float32"""
    rewards: np.ndarray
    """(B,) float32"""
    next_obs: np.ndarray
    """(B, obs_dim) float32: the true next observation, also at a truncation"""
    terminated: np.ndarray
    """(B,) bool: the episode ended in a terminal state; the return stops here"""
    truncated: np.ndarray
    """(B,) bool: the episode was cut (time limit, divergence); the return goes on"""
    discounts: np.ndarray | None = None
    """(B,) float32: the discount of the bootstrap, gamma ** steps, where `rewards` sums more than one
    step (n-step returns); None: one step, gamma"""


_FIELDS = ReplayBatch._fields[:-1]  # what the buffer stores; discounts are made at sampling


class ReplayBuffer:
    """`stride`: the rows one collection step adds (the number of envs of a vector env, added in
    env order), so that the same env's next transition lies `stride` rows on; n-step sampling
    follows it."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed=None, stride: int = 1):
        self.capacity = int(capacity)
        self.stride = int(stride)
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, act_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        # Kept apart because they mean different things to the critic target:
        # a termination ends the return, a truncation (time limit) does not.
        self.terminated = np.zeros(capacity, dtype=bool)
        self.truncated = np.zeros(capacity, dtype=bool)
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, obs, action, reward, next_obs, terminated, truncated) -> None:
        i = self.pos
        self.obs[i] = obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.next_obs[i] = next_obs
        self.terminated[i] = terminated
        self.truncated[i] = truncated
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def add_batch(self, obs, actions, rewards, next_obs, terminated, truncated) -> None:
        """Add one transition per env of a batch, in env order (as `add` called for each)."""
        n = len(rewards)
        if n > self.capacity:
            raise ValueError(f"a batch of {n} transitions does not fit a buffer of {self.capacity}")
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.actions[idx] = actions
        self.rewards[idx] = rewards
        self.next_obs[idx] = next_obs
        self.terminated[idx] = terminated
        self.truncated[idx] = truncated
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample_rows(self, batch_size: int) -> np.ndarray:
        """The uniform rows `sample` would draw next (the same draw from the buffer's generator)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        return self.rng.integers(0, self.size, size=batch_size)

    def future_rows(self, rows: np.ndarray, horizon: int) -> np.ndarray:
        """Hindsight replay's "future" strategy (Andrychowicz et al., 2017): for each row, a row of the
        same env and episode drawn uniformly from it and the `horizon` transitions after it, stopping at
        the episode's end and at the newest row."""
        newer = (self.pos - 1 - rows) % self.capacity
        ahead = np.zeros(len(rows), dtype=np.int64)
        going = ~(self.terminated[rows] | self.truncated[rows])
        for k in range(1, horizon + 1):
            going &= k * self.stride <= newer
            ahead += going
            row = (rows + k * self.stride) % self.capacity
            going &= ~(self.terminated[row] | self.truncated[row])
        return (rows + self.rng.integers(0, ahead + 1) * self.stride) % self.capacity

    def sample(self, batch_size: int, n_step: int = 1, gamma: float = 1.0, rows: np.ndarray | None = None) -> ReplayBatch:
        """Uniform rows; with n_step > 1 each row's reward is the discounted sum of up to n_step
        rewards of the same env (D4PG's n-step return), cut after a termination or truncation and
        at the newest row, with next_obs, terminated and discounts (gamma ** steps) of its last step.
        `rows`: these rows instead of a fresh draw (from `sample_rows`)."""
        idx = self.sample_rows(batch_size) if rows is None else rows
        if n_step == 1:
            return ReplayBatch(*(getattr(self, name)[idx] for name in _FIELDS))
        # Rows written after each sampled one; the same env's k-th next row exists if k * stride <= newer.
        newer = (self.pos - 1 - idx) % self.capacity
        rewards = self.rewards[idx].astype(np.float64)
        last = idx.copy()
        steps = np.ones(batch_size, dtype=np.int64)
        going = ~(self.terminated[idx] | self.truncated[idx])
        for k in range(1, n_step):
            going &= k * self.stride <= newer
            row = (idx + k * self.stride) % self.capacity
            rewards += np.where(going, gamma**k * self.rewards[row], 0.0)
            last = np.where(going, row, last)
            steps += going
            going &= ~(self.terminated[row] | self.truncated[row])
        return ReplayBatch(self.obs[idx], self.actions[idx], rewards.astype(np.float32), self.next_obs[last],
                           self.terminated[last], self.truncated[last], (gamma**steps).astype(np.float32))

    def state_dict(self) -> dict:
        # Only the filled part is stored; torch tensors so torch.load(weights_only=True) works.
        out = {name: torch.from_numpy(getattr(self, name)[: self.size].copy()) for name in _FIELDS}
        out.update(pos=self.pos, size=self.size, capacity=self.capacity,
                   rng=get_rng_state(self.rng))
        return out

    def load_state_dict(self, state: dict) -> None:
        """Restore a saved buffer; a larger buffer takes a saved one that never wrapped
        (a run extended beyond its first budget), which then goes on filling in order."""
        n = state["size"]
        wrapped = state["pos"] != n % state["capacity"]
        if state["capacity"] != self.capacity and (n > self.capacity or wrapped):
            raise ValueError(f"buffer capacity {self.capacity} cannot take the saved buffer "
                             f"(capacity {state['capacity']}, {n} transitions)")
        for name in _FIELDS:
            data = state[name]
            data = data.numpy() if isinstance(data, torch.Tensor) else np.asarray(data)
            getattr(self, name)[:n] = data
        self.pos = state["pos"] if state["capacity"] == self.capacity else n % self.capacity
        self.size = n
        set_rng_state(self.rng, state["rng"])
