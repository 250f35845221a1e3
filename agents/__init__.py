"""Environment-agnostic DDPG for Gymnasium envs with Box observation and action spaces."""
from .buffer import ReplayBatch, ReplayBuffer
from .config import DDPGConfig
from .ddpg import DDPG
from .noise import ActionNoise, GaussianNoise, OrnsteinUhlenbeckNoise, ZeroNoise, make_noise

__all__ = ["DDPG", "DDPGConfig", "ReplayBatch", "ReplayBuffer", "ActionNoise", "GaussianNoise",
           "OrnsteinUhlenbeckNoise", "ZeroNoise", "make_noise"]
