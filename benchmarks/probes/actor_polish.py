"""Is a trained actor only behind its critic? More actor steps against the frozen critic, then the greedy actor.

    python -m benchmarks.probes.actor_polish --checkpoint RUN_DIR [--updates 1000] [--lr 1e-4] [--episodes 500]

Evaluated with critic search (`arm_mj.evaluate --critic-search K`), a run's critic can pick
better actions than its actor gives. This loads a finished run, freezes its critic,
and gives the actor `--updates` more steps of its own training loss (`DDPG.actor_step`: -Q, the
saturation penalty, the search pull and action_l2 as the run's config sets them) on batches of the
run's replay buffer, with Adam's saved state, at `--lr` (default: the run's final rate). Then the
greedy actor runs the held-out goals. With 0 updates it gives back the run's own evaluation. The
checkpoint on disk is not changed. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from arm_mj.run.cli_support import OneLineParser, non_negative_int, positive_float, positive_int, reports_errors

SUMMARY_KEYS = ("success_rate", "mean_exits_after_reach", "failures_never_reached", "failures_reached_not_held",
                "failures_ended_at_joint_limit")


def polish(agent, replay_obs: torch.Tensor, updates: int, lr: float | None, seed: int = 0) -> None:
    """`updates` actor steps of `agent` at `lr` on batches of its config's size drawn from `replay_obs`
    (raw observations, (N, obs_dim)); the critic, the targets and the observation statistics stay."""
    rows = np.random.default_rng(seed)
    for _ in range(updates):
        batch = replay_obs[rows.integers(0, len(replay_obs), agent.config.batch_size)]
        agent.actor_step(agent._norm(batch.float().to(agent.device)), lr=lr)


@reports_errors
def main(argv=None) -> int:
    parser = OneLineParser(prog="python -m benchmarks.probes.actor_polish", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, help="a finished run's directory or checkpoint.pt")
    parser.add_argument("--updates", type=non_negative_int, default=1000, help="actor steps (default 1000)")
    parser.add_argument("--lr", type=positive_float, default=None,
                        help="the actor's rate for them (default: the run's own rate at its last update)")
    parser.add_argument("--episodes", type=positive_int, default=500, help="held-out goals (default 500)")
    args = parser.parse_args(argv)

    from arm_mj.env.gym_env import make_env
    from arm_mj.run import checkpoint
    from arm_mj.run.config import TrainConfig
    from arm_mj.run.heldout import HeldOutEvaluator
    from arm_mj.run.policy import GreedyPolicy, agent_from_state, check_same_model

    state = checkpoint.load(args.checkpoint)
    cfg = TrainConfig(**checkpoint.run_config(state))
    check_same_model(state, cfg, f"checkpoint {args.checkpoint}")
    env = make_env(cfg.model, cfg.mode, **cfg.env_kwargs())
    agent = agent_from_state(state, env.action_space)
    lr = agent.actor_lr() if args.lr is None else args.lr
    polish(agent, state["buffer"]["obs"], args.updates, lr)
    evaluator = HeldOutEvaluator(env, args.episodes, lambda: make_env(cfg.model, cfg.mode, **cfg.env_kwargs()))
    try:
        summary, _ = evaluator.run(GreedyPolicy(agent))
    finally:
        evaluator.close()
    print(json.dumps({"checkpoint": str(args.checkpoint), "actor_updates": args.updates, "lr": lr,
                      "episodes": args.episodes, **{k: summary[k] for k in SUMMARY_KEYS}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
