"""Environment-agnostic DDPG for Gymnasium envs with Box observation and action spaces."""
from .buffer import ReplayBuffer
from .config import DDPGConfig
from .ddpg import DDPG
from .noise import GaussianNoise, OrnsteinUhlenbeckNoise, ZeroNoise, make_noise

__all__ = ["DDPG", "DDPGConfig", "ReplayBuffer", "GaussianNoise",
           "OrnsteinUhlenbeckNoise", "ZeroNoise", "make_noise"]
