"""What a trained policy does where it fails with a joint on its stop: the actor's
pre-tanh output on that joint and the critic's gradient along it.

    python -m benchmarks.stuck_joints --checkpoint runs/n_links_060/4-links-torque-s1 --episodes 100

For every held-out goal missed with a joint on one of its stops, at the last state:
whether the greedy action presses the joint further into the stop, the actor's
pre-tanh output u there (tanh passes 1 - tanh(u)^2 of the critic's gradient: 0.07 at
|u| = 2, 2e-4 at 5), and dQ/da along the joint, signed so that positive means "press
harder". A critic that says "let go" behind a saturated u is a frozen actor; a critic
that says "press harder" is a critic wrong about being stuck (the true value of staying
is about reward / (1 - gamma)).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics

import numpy as np
import torch

from arm_mj.run.heldout import EVAL_SEED


@dataclasses.dataclass
class StuckJoint:
    goal: int
    """index of the held-out goal (reset seed EVAL_SEED + goal)"""
    joint: int
    pre_tanh: float
    """the actor's output on this joint before the tanh"""
    presses: bool
    """the greedy action pushes the joint further into its stop"""
    dq_press: float
    """dQ/da along the joint, positive towards the stop"""
    q: float
    """the critic's value of the greedy action there"""
    stay_value: float
    """reward / (1 - gamma): what staying there for ever is worth"""


def stuck_joints(agent, env, episodes: int) -> list[StuckJoint]:
    """The stuck joints of `agent`'s greedy policy over the first `episodes` held-out goals of `env`."""
    from arm_mj.env.rollout import run_episode

    physics = env.unwrapped.physics
    found = []
    last = {}

    def keep_last(_env, obs, info):
        last["obs"], last["info"] = obs, info

    for goal in range(episodes):
        result = run_episode(env, lambda o: agent.act(o, explore=False), seed=EVAL_SEED + goal, on_step=keep_last)
        sides = physics.joint_limit_sides()
        if result.success or not sides.any():
            continue
        # The reward is exactly the sum of its reward_* terms (arm_mj.env.gym_env).
        reward = sum(v for k, v in last["info"].items() if k.startswith("reward_"))
        obs_t = agent._norm(torch.as_tensor(last["obs"][None], dtype=torch.float32, device=agent.device))
        with torch.no_grad():
            pre_tanh = agent.actor.net(obs_t)[0].cpu().numpy()
            greedy = agent.actor(obs_t)
        action = greedy.clone().requires_grad_(True)
        q = agent.critic(obs_t, action).sum()
        (grad,) = torch.autograd.grad(q, action)
        for j in np.flatnonzero(sides):
            side = float(sides[j])
            found.append(StuckJoint(goal, int(j), float(pre_tanh[j]), bool(action[0, j].item() * side > 0),
                                    float(grad[0, j].item() * side), float(q.item()),
                                    float(reward) / (1.0 - agent.config.gamma)))
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", required=True, help="run directory or checkpoint.pt")
    parser.add_argument("--episodes", type=int, default=100, help="held-out goals to step (default 100)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    from arm_mj.run.policy import load_policy

    policy, env, _ = load_policy(args.checkpoint)
    try:
        found = stuck_joints(policy.agent, env, args.episodes)
    finally:
        env.close()
    print("| goal | joint | presses into the stop | pre-tanh u | dQ/da towards the stop | Q | staying is worth |")
    print("|---:|---:|---|---:|---:|---:|---:|")
    for s in found:
        print(f"| {s.goal} | {s.joint} | {'yes' if s.presses else 'no'} | {s.pre_tanh:+.2f} | {s.dq_press:+.3f} "
              f"| {s.q:.2f} | {s.stay_value:.2f} |")
    if found:
        goals = len({s.goal for s in found})
        print(f"\n{len(found)} stuck joints on {goals} of {args.episodes} goals: "
              f"{sum(s.presses for s in found)} pressed into the stop, "
              f"{sum(abs(s.pre_tanh) > 2 for s in found)} with |u| > 2 (median |u| "
              f"{statistics.median(abs(s.pre_tanh) for s in found):.2f}); the critic says press harder at "
              f"{sum(s.dq_press > 0 for s in found)} and let go at {sum(s.dq_press < 0 for s in found)}; "
              f"Q above the value of staying at {sum(s.q > s.stay_value for s in found)}")
    else:
        print(f"no goal of {args.episodes} was missed with a joint on its stop")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
