"""A trained policy back from a checkpoint, with the env it was trained on."""

from __future__ import annotations

from agents import DDPG, DDPGConfig
from arm_mj.env.gym_env import make_env
from arm_mj.run import checkpoint
from arm_mj.run.config import TrainConfig


def run_config(state: dict) -> dict:
    """The TrainConfig a checkpoint was trained with (stored as 'train_config' before 0.2)."""
    return state["run_config"] if "run_config" in state else state["train_config"]


def load_policy(checkpoint_path, device: str | None = "cpu"):
    """(greedy policy, env, TrainConfig) from a checkpoint: the env is built as the run trained."""
    state = checkpoint.load(checkpoint_path)
    cfg = TrainConfig(**run_config(state))
    env = make_env(cfg.model, cfg.mode, **cfg.env_kwargs())
    if env.observation_space.shape[0] != state["obs_dim"]:
        raise checkpoint.CheckpointError(
            f"checkpoint {checkpoint_path} was trained with {state['obs_dim']} observations but "
            f"{cfg.model} ({cfg.mode}) gives {env.observation_space.shape[0]}: the model file changed"
        )
    agent = DDPG(state["obs_dim"], env.action_space.low, env.action_space.high,
                 DDPGConfig.from_dict(state["agent"]["config"]), device=device)
    agent.load_state_dict(state["agent"])
    return (lambda obs: agent.act(obs, explore=False)), env, cfg
