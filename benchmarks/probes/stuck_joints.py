"""What a trained policy does where it fails with a joint on its stop: the actor's
pre-tanh output on that joint and the critic's gradient along it.

    python -m benchmarks.probes.stuck_joints --checkpoint RUN_DIR [--episodes 100] [--gammas 0.95]

For every held-out goal missed with a joint on one of its stops, at the last state:
whether the greedy action presses the joint further into the stop, the actor's
pre-tanh output u there (tanh passes 1 - tanh(u)^2 of the critic's gradient: 0.07 at
|u| = 2, 2e-4 at 5), and dQ/da along the joint, signed so that positive means "press
harder". A critic that says "let go" behind a saturated u is a frozen actor; a critic
that says "press harder" is a critic wrong about being stuck (the true value of staying
is about reward / (1 - gamma)). Each stuck goal is then run again from the same start
by the planned-pose reference (arm_mj.reference.planned_policy), and both episodes'
returns discounted at the learner's own gamma are compared: where the plan's is higher,
the trap is not what the learner's objective asks for, but a learner's failure.
`--gammas G ...` compares the same two episodes at other discounts as well: where the
plan's return is higher at a longer horizon only, the trap is what a discount of the
learner's own asks for.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics

import numpy as np
import torch

from arm_mj.render.gl import ignore_gl_setting
from arm_mj.run.cli_support import OneLineParser, positive_int, reports_errors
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
    policy_return: float
    """the policy's episode return from the start, discounted at the learner's gamma"""
    plan_return: float
    """the planned-pose reference's return from the same start, discounted the same"""
    plan_success: bool
    """the planned-pose reference met the hold rule on this goal"""
    other_discounts: dict = dataclasses.field(default_factory=dict)
    """gamma -> (policy's, planned pose's) returns discounted at that gamma, for each of --gammas"""


class _Discounted:
    """An episode's on_step hook: its rewards, their sum discounted at gamma, and its last observation and reward."""

    def __init__(self, gamma: float):
        self.gamma, self.rewards, self.obs, self.reward = gamma, [], None, 0.0

    def __call__(self, _env, obs, info):
        # The reward is exactly the sum of its reward_* terms (arm_mj.env.gym_env); the reset's info has none.
        if self.obs is not None:
            self.reward = float(sum(v for k, v in info.items() if k.startswith("reward_")))
            self.rewards.append(self.reward)
        self.obs = obs

    def value_at(self, gamma: float) -> float:
        value, discount = 0.0, 1.0
        for reward in self.rewards:
            value += discount * reward
            discount *= gamma
        return value

    @property
    def value(self) -> float:
        return self.value_at(self.gamma)


def stuck_joints(agent, env, episodes: int, gammas=()) -> list[StuckJoint]:
    """The stuck joints of `agent`'s greedy policy over the first `episodes` held-out goals of
    `env`; each also compares the two episodes' returns at every discount in `gammas`."""
    from arm_mj.env.rollout import run_episode
    from arm_mj.reference import planned_policy

    physics, gamma = env.unwrapped.physics, agent.config.gamma
    plan = planned_policy(env)
    found = []

    for goal in range(episodes):
        policy_run = _Discounted(gamma)
        result = run_episode(env, lambda o: agent.act(o, explore=False), seed=EVAL_SEED + goal, on_step=policy_run)
        sides = physics.joint_limit_sides()
        if result.success or not sides.any():
            continue
        plan_run = _Discounted(gamma)
        planned = run_episode(env, plan, seed=EVAL_SEED + goal, on_step=plan_run)
        obs_t = agent._norm(torch.as_tensor(policy_run.obs[None], dtype=torch.float32, device=agent.device))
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
                                    policy_run.reward / (1.0 - gamma), policy_run.value, plan_run.value,
                                    bool(planned.success),
                                    {g: (policy_run.value_at(g), plan_run.value_at(g)) for g in gammas}))
    return found


@reports_errors
def main(argv=None) -> int:
    ignore_gl_setting()  # before MuJoCo is imported: nothing here renders
    parser = OneLineParser(prog="python -m benchmarks.probes.stuck_joints", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, help="run directory or checkpoint.pt")
    parser.add_argument("--episodes", type=positive_int, default=100, help="held-out goals to step (default 100)")
    parser.add_argument("--gammas", type=float, nargs="+", default=[], metavar="G",
                        help="other discounts to compare the policy's and the planned pose's returns at")
    args = parser.parse_args(argv)
    bad = [g for g in args.gammas if not 0.0 <= g < 1.0]
    if bad:
        parser.error(f"--gammas must lie in [0, 1), got {', '.join(map(str, bad))}; give discounts such as 0.95")
    torch.set_num_threads(1)
    from arm_mj.run.policy import load_policy

    policy, env, _ = load_policy(args.checkpoint)
    try:
        found = stuck_joints(policy.agent, env, args.episodes, tuple(args.gammas))
    finally:
        env.close()
    print("| goal | joint | presses into the stop | pre-tanh u | dQ/da towards the stop | Q | staying is worth "
          "| discounted return: policy / planned pose | planned pose holds it |")
    print("|---:|---:|---|---:|---:|---:|---:|---|---|")
    for s in found:
        print(f"| {s.goal} | {s.joint} | {'yes' if s.presses else 'no'} | {s.pre_tanh:+.2f} | {s.dq_press:+.3f} "
              f"| {s.q:.2f} | {s.stay_value:.2f} | {s.policy_return:+.2f} / {s.plan_return:+.2f} "
              f"| {'yes' if s.plan_success else 'no'} |")
    if found:
        goals = len({s.goal for s in found})
        print(f"\n{len(found)} stuck joints on {goals} of {args.episodes} goals: "
              f"{sum(s.presses for s in found)} pressed into the stop, "
              f"{sum(abs(s.pre_tanh) > 2 for s in found)} with |u| > 2 (median |u| "
              f"{statistics.median(abs(s.pre_tanh) for s in found):.2f}); the critic says press harder at "
              f"{sum(s.dq_press > 0 for s in found)} and let go at {sum(s.dq_press < 0 for s in found)}; "
              f"Q above the value of staying at {sum(s.q > s.stay_value for s in found)}")
        by_goal = {s.goal: s for s in found}.values()
        print(f"the planned pose holds {sum(s.plan_success for s in by_goal)} of those {goals} goals from the same "
              f"starts, and its return discounted at the learner's gamma is higher than the policy's on "
              f"{sum(s.plan_return > s.policy_return for s in by_goal)}")
        for g in args.gammas:
            higher = sum(s.other_discounts[g][1] > s.other_discounts[g][0] for s in by_goal)
            print(f"at gamma {g:g}, the planned pose's discounted return is higher than the policy's on {higher} "
                  f"of those {goals} goals")
    else:
        print(f"no goal of {args.episodes} was missed with a joint on its stop")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
