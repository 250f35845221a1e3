"""What a policy does with the seeds' `square` goals, part of which no arm can reach.

    python -m benchmarks.unreachable --checkpoint RUN_DIR [--episodes 200]

For goals beyond the reach R, the best a finger can do is the closest reachable
point, R along the line to the goal: the excess distance (final distance minus
|goal| - R) is ~0 when the arm points straight at the goal, as the tutorial's did.
"""

from __future__ import annotations

import argparse

import numpy as np

from arm_mj.evaluation import EVAL_SEED


def analyse(env, policy, episodes: int) -> dict:
    from arm_mj.evaluation import run_episode

    reach = env.unwrapped.task.reach
    reachable, unreachable = [], []
    for i in range(episodes):
        result = run_episode(env, policy, EVAL_SEED + i)
        goal_radius = float(np.linalg.norm(env.unwrapped.physics.target()))
        if goal_radius > reach:
            unreachable.append(result.final_distance - (goal_radius - reach))
        else:
            reachable.append(result.success)
    return {
        "episodes": episodes,
        "unreachable_share": len(unreachable) / episodes,
        "success_on_reachable": float(np.mean(reachable)) if reachable else None,
        "unreachable_excess_distance_median_m": float(np.median(unreachable)) if unreachable else None,
        "unreachable_excess_distance_p90_m": float(np.quantile(unreachable, 0.9)) if unreachable else None,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.unreachable", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args(argv)
    from arm_mj.evaluate import load_policy

    policy, env, cfg = load_policy(args.checkpoint)
    if cfg.goal_mode != "square":
        print(f"note: {args.checkpoint} trained on {cfg.goal_mode} goals; evaluating it on square goals")
        from arm_mj.gym_env import make_env

        env = make_env(cfg.model, cfg.mode, goal_mode="square")
    report = analyse(env, policy, args.episodes)
    print("| checkpoint | unreachable goals | success on reachable goals | excess distance on unreachable, "
          "median / 90th pct (cm) |")
    print("|---|---:|---:|---:|")
    print(f"| {args.checkpoint} | {100 * report['unreachable_share']:.0f}% | "
          f"{100 * report['success_on_reachable']:.0f}% | {100 * report['unreachable_excess_distance_median_m']:.2f} / "
          f"{100 * report['unreachable_excess_distance_p90_m']:.2f} |")


if __name__ == "__main__":
    main()
