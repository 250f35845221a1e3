"""The greedy policy of an agent, and a trained one back from a checkpoint with the env it was trained on."""

from __future__ import annotations

import numpy as np

from agents import DDPG, DDPGConfig
from arm_mj.env.gym_env import make_env
from arm_mj.env.models import ModelError, load_arm
from arm_mj.run import checkpoint
from arm_mj.run.config import TrainConfig


class GreedyPolicy:
    """The agent's noiseless actions: called on one observation, or `batch` on (n, obs_dim)
    for an evaluator that steps several envs at once."""

    def __init__(self, agent: DDPG):
        self.agent = agent

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.agent.act(obs, explore=False)

    def batch(self, obs: np.ndarray) -> np.ndarray:
        return self.agent.act_batch(obs, explore=False)


def check_same_model(state: dict, cfg: TrainConfig, where) -> None:
    """Refuse a model that is not the one the checkpoint was trained on."""
    saved = state.get("metadata", {}).get("model_fingerprint")
    try:
        arm = load_arm(cfg.model, cfg.mode)
    except ModelError as err:
        raise checkpoint.CheckpointError(f"{where} was trained on the model {cfg.model}, which cannot be loaded "
                                         f"now ({err})") from None
    if saved is not None and arm.fingerprint() != saved:
        raise checkpoint.CheckpointError(
            f"{where} was trained on another model than {arm.source} is now (the compiled models differ: "
            f"fingerprint {saved[:12]} in the checkpoint, {arm.fingerprint()[:12]} now): restore the model "
            f"file the run was trained on, or train a new run")


def load_policy(checkpoint_path, device: str | None = "cpu"):
    """(greedy policy, env, TrainConfig) from a checkpoint: the env is built as the run trained."""
    state = checkpoint.load(checkpoint_path)
    cfg = TrainConfig(**checkpoint.run_config(state))
    check_same_model(state, cfg, f"checkpoint {checkpoint_path}")
    env = make_env(cfg.model, cfg.mode, **cfg.env_kwargs())
    if env.observation_space.shape[0] != state["obs_dim"]:
        raise checkpoint.CheckpointError(
            f"checkpoint {checkpoint_path} was trained with {state['obs_dim']} observations but "
            f"{cfg.model} ({cfg.mode}) gives {env.observation_space.shape[0]}: the model file changed"
        )
    return GreedyPolicy(agent_from_state(state, env.action_space, device)), env, cfg


def agent_from_state(state: dict, action_space, device: str | None = "cpu") -> DDPG:
    """The trained agent in a loaded checkpoint, for an env with `action_space`."""
    agent = DDPG(state["obs_dim"], action_space.low, action_space.high,
                 DDPGConfig.from_dict(state["agent"]["config"]), device=device)
    agent.load_state_dict(state["agent"])
    return agent
