"""Evaluate a trained checkpoint on the held-out goals.

    python -m arm_mj.evaluate --checkpoint runs/two_link-kinematic-random-s0 [--episodes 100] [--out eval.json]

Success is the hold rule met before the time limit. Prints and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def load_policy(checkpoint_path, device: str | None = "cpu"):
    """(greedy policy, env) from a checkpoint: the env is built as the run trained."""
    from agents import DDPG, DDPGConfig
    from arm_mj import checkpoint
    from arm_mj.gym_env import make_env
    from arm_mj.training import TrainConfig, _env_kwargs

    state = checkpoint.load(checkpoint_path)
    cfg = TrainConfig(**state["train_config"])
    env = make_env(cfg.model, cfg.mode, **_env_kwargs(cfg))
    if env.observation_space.shape[0] != state["obs_dim"]:
        raise checkpoint.CheckpointError(
            f"checkpoint {checkpoint_path} was trained with {state['obs_dim']} observations but "
            f"{cfg.model} ({cfg.mode}) gives {env.observation_space.shape[0]}: the model file changed"
        )
    agent = DDPG(state["obs_dim"], env.action_space.low, env.action_space.high,
                 DDPGConfig.from_dict(state["agent"]["config"]), device=device)
    agent.load_state_dict(state["agent"])
    return (lambda obs: agent.act(obs, explore=False)), env, cfg


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m arm_mj.evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, help="checkpoint.pt or its run directory")
    parser.add_argument("--episodes", type=int, default=100, help="held-out goals (default 100)")
    parser.add_argument("--out", help="JSON file to write (default: <run dir>/evaluation.json)")
    args = parser.parse_args(argv)

    from arm_mj import evaluation

    policy, env, cfg = load_policy(args.checkpoint)
    summary, results = evaluation.evaluate(env, policy, args.episodes)
    env.close()
    summary = {"checkpoint": str(args.checkpoint), "model": cfg.model, "mode": cfg.mode,
               "goal_mode": cfg.goal_mode, **summary}
    run_dir = Path(args.checkpoint) if Path(args.checkpoint).is_dir() else Path(args.checkpoint).parent
    out = Path(args.out) if args.out else run_dir / "evaluation.json"
    out.write_text(json.dumps({**summary, "episodes_detail": [r.__dict__ for r in results]}, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
