"""Exploration noise with optional linear sigma decay.

Samples are in units of the normalised action range; the agent scales them by
half the action range, so sigma means the same thing for every env.
"""
from __future__ import annotations

import abc

import numpy as np

from .rng import get_rng_state, set_rng_state


class ActionNoise(abc.ABC):
    """Exploration noise: one sample per call, `reset()` at each episode start (as SB3's
    ActionNoise), with an optional linear decay of sigma over the calls."""

    def __init__(self, size: int, sigma: float, seed=None, decay_steps: int = 0,
                 sigma_final: float | None = None):
        self.size = int(size)
        self.sigma_initial = float(sigma)
        self.sigma_final = float(sigma if sigma_final is None else sigma_final)
        self.decay_steps = int(decay_steps)
        self.calls = 0
        self.rng = np.random.default_rng(seed)

    @property
    def sigma(self) -> float:
        if self.decay_steps <= 0:
            return self.sigma_initial
        frac = min(1.0, self.calls / self.decay_steps)
        return self.sigma_initial + frac * (self.sigma_final - self.sigma_initial)

    def step(self) -> None:
        self.calls += 1

    def reset(self, envs: np.ndarray | None = None) -> None:
        """A new episode starts (for a batch: in the rows `envs`, None for all)."""

    def __call__(self) -> np.ndarray:
        sample = self._sample(self.sigma)
        self.step()
        return sample.astype(np.float32)

    def batch(self, n: int) -> np.ndarray:
        """(n, size): one sample for each env of a batch; sigma decays per transition."""
        sample = self._sample_batch(self.sigma, n)
        self.calls += n
        return sample.astype(np.float32)

    def _sample_batch(self, sigma: float, n: int) -> np.ndarray:
        return sigma * self.rng.standard_normal((n, self.size))

    @abc.abstractmethod
    def _sample(self, sigma: float) -> np.ndarray:
        """One draw of the noise at standard deviation `sigma`."""

    def state_dict(self) -> dict:
        return {"calls": self.calls, "rng": get_rng_state(self.rng)}

    def load_state_dict(self, state: dict) -> None:
        self.calls = int(state["calls"])
        set_rng_state(self.rng, state["rng"])


class GaussianNoise(ActionNoise):
    def _sample(self, sigma):
        return sigma * self.rng.standard_normal(self.size)


class OrnsteinUhlenbeckNoise(ActionNoise):
    """Temporally correlated noise from the DDPG paper: dx = -theta x dt + sigma dW."""

    def __init__(self, size: int, sigma: float, theta: float = 0.15, dt: float = 1.0,
                 seed=None, decay_steps: int = 0, sigma_final: float | None = None):
        super().__init__(size, sigma, seed, decay_steps, sigma_final)
        self.theta, self.dt = float(theta), float(dt)
        self.state = np.zeros(self.size)
        self.batch_state: np.ndarray | None = None

    def reset(self, envs: np.ndarray | None = None) -> None:
        # A new episode must not inherit the previous episode's drift.
        self.state = np.zeros(self.size)
        if envs is None:
            self.batch_state = None
        elif self.batch_state is not None:
            self.batch_state[envs] = 0.0

    def _sample_batch(self, sigma, n):
        if self.batch_state is None or self.batch_state.shape[0] != n:
            self.batch_state = np.zeros((n, self.size))
        self.batch_state = (self.batch_state - self.theta * self.batch_state * self.dt
                            + sigma * np.sqrt(self.dt) * self.rng.standard_normal((n, self.size)))
        return self.batch_state.copy()

    def _sample(self, sigma):
        self.state = (self.state - self.theta * self.state * self.dt
                      + sigma * np.sqrt(self.dt) * self.rng.standard_normal(self.size))
        return self.state.copy()

    def state_dict(self) -> dict:
        batch = None if self.batch_state is None else self.batch_state.tolist()
        return {**super().state_dict(), "ou_state": self.state.tolist(), "ou_batch_state": batch}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.state = np.asarray(state["ou_state"], dtype=np.float64)
        batch = state.get("ou_batch_state")
        self.batch_state = None if batch is None else np.asarray(batch, dtype=np.float64)


class ZeroNoise(ActionNoise):
    """noise="none": the same interface, always zero."""

    def __init__(self, size: int, seed=None):
        super().__init__(size, 0.0, seed)

    def _sample(self, sigma):
        return np.zeros(self.size)

    def _sample_batch(self, sigma, n):
        return np.zeros((n, self.size))


class HeldUniform:
    """Uniform exploring actions held for several steps: temporally-extended epsilon-greedy
    (Dabney, Ostrovski and Barreto, 2021). An env that starts a uniform action keeps it for a
    duration drawn from a zeta distribution, P(k) proportional to k^-exponent, at most `max_steps`.

    A joint pressed on its stop unfolds only under many steps of the same push, which single
    uniform steps among policy steps do not give. The draws use the caller's generator, so the
    agent's stream (and a resume) decides them."""

    def __init__(self, exponent: float, max_steps: int):
        self.exponent, self.max_steps = float(exponent), int(max_steps)
        self.left = np.zeros(0, dtype=np.int64)
        self.action = np.zeros((0, 0), dtype=np.float32)

    def apply(self, action: np.ndarray, start: np.ndarray, draw, rng: np.random.Generator) -> np.ndarray:
        """`action` (n, act_dim) with the held rows replaced. `start`: the rows whose epsilon draw
        asks for a uniform action (ignored where one is already held); `draw(k)`: k uniform actions."""
        n = action.shape[0]
        if self.left.shape[0] != n:
            self.left = np.zeros(n, dtype=np.int64)
            self.action = np.zeros(action.shape, dtype=np.float32)
        held = self.left > 0
        start = start & ~held
        count = int(start.sum())
        self.action[start] = draw(count)
        self.left[start] = np.minimum(rng.zipf(self.exponent, count), self.max_steps)
        use = held | start
        action = action.copy()
        action[use] = self.action[use]
        self.left[use] -= 1
        return action

    def end(self, envs: np.ndarray | None = None) -> None:
        """Episodes end in the rows `envs` (None: all): a held action does not outlive its episode."""
        if envs is None:
            self.left[:] = 0
        elif self.left.shape[0]:
            self.left[envs] = 0

    def state_dict(self) -> dict:
        return {"left": self.left.tolist(), "action": self.action.tolist()}

    def load_state_dict(self, state: dict) -> None:
        self.left = np.asarray(state["left"], dtype=np.int64)
        # Saved before the first exploring step there are no rows, and [] comes back 1-D: harmless,
        # because `apply` sizes both arrays afresh whenever the number of envs differs from left's.
        self.action = np.asarray(state["action"], dtype=np.float32)


def make_noise(config, size: int, seed=None) -> ActionNoise:
    if config.noise == "gaussian":
        return GaussianNoise(size, config.noise_sigma, seed=seed,
                             decay_steps=config.noise_decay_steps,
                             sigma_final=config.noise_sigma_final)
    if config.noise == "ou":
        return OrnsteinUhlenbeckNoise(size, config.noise_sigma, theta=config.ou_theta,
                                      seed=seed, decay_steps=config.noise_decay_steps,
                                      sigma_final=config.noise_sigma_final)
    if config.noise == "none":
        return ZeroNoise(size, seed=seed)
    raise ValueError(f"noise must be gaussian, ou or none, got {config.noise!r}")
