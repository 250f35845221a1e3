"""The greedy policy of an agent, and a trained one back from a checkpoint with the env it was trained on."""

from __future__ import annotations

import dataclasses
import hashlib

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


class CriticSearchPolicy:
    """The greedy action, unless the agent's critic values one of `candidates` uniform random
    actions more than it by over `margin`: then that one. An evaluation option, not DDPG's policy.

    Where a policy fails with a joint on its stop, the actor's gradient keeps it pressing, yet the
    critic often values another action far from it more. The margin keeps a candidate the critic prefers only by its noise from kicking a held finger off
    the goal. Each state draws its own candidates from a hash of its observation, so an episode
    is the same whether it runs alone or in a batch, and run again."""

    def __init__(self, agent: DDPG, candidates: int = 64, margin: float = 0.3):
        self.agent, self.candidates, self.margin = agent, candidates, margin

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.batch(np.asarray(obs)[None])[0]

    def _candidates(self, obs: np.ndarray) -> np.ndarray:
        agent = self.agent
        rows = []
        for row in np.asarray(obs, dtype=np.float32):
            seed = int.from_bytes(hashlib.blake2b(row.tobytes(), digest_size=8).digest(), "little")
            rows.append(np.random.default_rng(seed).uniform(agent.action_low, agent.action_high,
                                                            (self.candidates, len(agent.action_low))))
        return np.stack(rows)

    def batch(self, obs: np.ndarray) -> np.ndarray:
        import torch

        agent = self.agent
        greedy = agent.act_batch(obs, explore=False)  # (n, m)
        was_training = agent.critic.training
        agent.critic.eval()  # batch norm, where configured, must not move on these states
        with torch.no_grad():
            obs_t = agent._norm(torch.as_tensor(np.asarray(obs, dtype=np.float32), device=agent.device))
            greedy_t = torch.as_tensor(greedy, device=agent.device)
            best, preferred = agent.critic_preferred(
                obs_t, agent.critic(obs_t, greedy_t).float(),
                torch.as_tensor(self._candidates(obs), dtype=torch.float32, device=agent.device), self.margin)
        agent.critic.train(was_training)
        return np.where(preferred.cpu().numpy()[:, None], best.cpu().numpy(), greedy).astype(np.float32)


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


def train_config(state: dict, where) -> TrainConfig:
    """The TrainConfig a checkpoint was trained with; CheckpointError where it holds none, or
    another program's (a dm_control bridge run's), or one this code cannot read."""
    stored = checkpoint.run_config(state, str(where))
    unknown = sorted(set(stored) - {f.name for f in dataclasses.fields(TrainConfig)})
    if unknown:
        kind = "a dm_control bridge run (benchmarks.dmc_bridge)" if "task" in stored else "not an arm_mj.train run"
        raise checkpoint.CheckpointError(
            f"{where} is {kind}: its run config has fields python -m arm_mj.train does not know "
            f"({', '.join(unknown)}); pass a run of python -m arm_mj.train")
    try:
        return TrainConfig(**stored)
    except (TypeError, ValueError) as err:
        raise checkpoint.CheckpointError(f"{where} holds a run config this code cannot use ({err}); pass a run "
                                         f"of python -m arm_mj.train") from None


def load_policy(checkpoint_path, device: str | None = "cpu"):
    """(greedy policy, env, TrainConfig) from a checkpoint: the env is built as the run was evaluated
    (its training starts, with --curled-starts, are not the held-out ones)."""
    state = checkpoint.load(checkpoint_path)
    cfg = train_config(state, f"checkpoint {checkpoint_path}")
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
