"""Are the goals where the finger-straight-at-the-goal reference ends on a joint stop reachable at all?

    python -m benchmarks.probes.joint_space_plan [--model four_link] [--mode torque] [--episodes 100]

Runs both reference controllers of `arm_mj.reference` over the same held-out goals of one arm:
damped least-squares IK (the finger straight at the goal) and the planned pose (a pose inside
the joint limits, reached straight through joint space, which no stop can trap). Prints each
one's success and failures, then how many of the goals DLS IK misses with a joint on its stop
the planned pose holds from the same start.
"""

from __future__ import annotations

import argparse

from arm_mj.render.gl import ignore_gl_setting
from arm_mj.run.cli_support import OneLineParser, positive_int, reports_errors


def compare(model: str, mode: str, episodes: int) -> tuple[dict[str, dict], int, int]:
    """({reference: held-out summary}, goals DLS IK missed on a stop, of them held by the planned pose)."""
    from arm_mj.env.gym_env import make_env
    from arm_mj.reference import REFERENCES
    from arm_mj.run.heldout import evaluate

    env = make_env(model, mode)
    try:
        runs = {name: evaluate(env, policy(env), episodes) for name, policy in REFERENCES.items()}
    finally:
        env.close()
    dls, planned = runs["DLS IK"][1], runs["planned pose"][1]
    trapped = [i for i, r in enumerate(dls) if not r.success and r.ended_at_limit]
    return {name: summary for name, (summary, _) in runs.items()}, len(trapped), sum(planned[i].success for i in trapped)


@reports_errors
def main(argv=None) -> int:
    ignore_gl_setting()  # before MuJoCo is imported: nothing here renders
    parser = OneLineParser(prog="python -m benchmarks.probes.joint_space_plan", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default="four_link", help="a bundled arm or an MJCF file (default four_link)")
    parser.add_argument("--mode", default="torque", choices=["kinematic", "position", "torque"])
    parser.add_argument("--episodes", type=positive_int, default=100, help="held-out goals (default 100)")
    args = parser.parse_args(argv)
    summaries, trapped, held = compare(args.model, args.mode, args.episodes)
    print(f"{args.model} {args.mode}, {args.episodes} held-out goals\n")
    print("| reference | success | median steps to success | never reached / not held / on a stop |")
    print("|---|---:|---:|---|")
    for name, s in summaries.items():
        steps = "–" if s["median_steps_to_success"] is None else f"{s['median_steps_to_success']:.0f}"
        print(f"| {name} | {100 * s['success_rate']:.1f}% | {steps} | {s['failures_never_reached']} / "
              f"{s['failures_reached_not_held']} / {s['failures_ended_at_joint_limit']} |")
    print(f"\nthe planned pose holds {held} of the {trapped} goals DLS IK misses with a joint on its stop")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
