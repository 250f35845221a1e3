"""What a policy does with the tutorial's `square` goals, part of which no arm can reach.

    python -m benchmarks.probes.unreachable --checkpoint RUN_DIR [RUN_DIR ...] [--pointing] [--episodes 200]

Square goals are uniform over the square of side 2R around the base, as the
tutorial drew them: the corners lie beyond the reach R, and a small disc
around the base is inside the hole the joint stops leave (radius r_min). For
an unreachable goal the best a finger can do is the closest reachable point,
on the line from the base to the goal, at R or at r_min. The excess distance
(final distance minus the distance from the goal to that point) is ~0 when the
arm points straight at the goal, as the tutorial's did. A goal point out of
reach can still be held: the finger only has to be inside its 4 cm square.
"""

from __future__ import annotations

import argparse

import numpy as np

from arm_mj.render.gl import ignore_gl_setting
from arm_mj.run.cli_support import OneLineParser, positive_int, reports_errors
from arm_mj.run.heldout import EVAL_SEED


def analyse(env, policy, episodes: int) -> dict:
    """Success on the reachable goals, and the excess distance on the unreachable ones."""
    from arm_mj.env.rollout import run_episode

    task = env.unwrapped.task
    reach, hole = task.reach, task.r_min
    reachable, beyond, inside_hole, touched = [], [], [], []
    for i in range(episodes):
        result = run_episode(env, policy, EVAL_SEED + i)
        radius = float(np.linalg.norm(env.unwrapped.physics.target()))
        if radius > reach:
            beyond.append(result.final_distance - (radius - reach))
            touched.append(result.success)
        elif radius < hole:
            inside_hole.append(result.final_distance - (hole - radius))
            touched.append(result.success)
        else:
            reachable.append(result.success)
    unreachable = beyond + inside_hole
    return {
        "episodes": episodes,
        "unreachable_share": len(unreachable) / episodes,
        "beyond_reach_share": len(beyond) / episodes,
        "inside_hole_share": len(inside_hole) / episodes,
        "success_on_reachable": float(np.mean(reachable)) if reachable else None,
        # A goal point out of reach can still have part of its 4 cm square within reach.
        "success_on_unreachable": float(np.mean(touched)) if touched else None,
        "unreachable_excess_distance_median_m": float(np.median(unreachable)) if unreachable else None,
        "unreachable_excess_distance_p90_m": float(np.quantile(unreachable, 0.9)) if unreachable else None,
    }


def pointing_policy(env):
    """Two-link inverse kinematics, clipped to the elbow's stop: on an unreachable goal
    the finger ends at the closest reachable point, on the line from the base to the goal."""
    physics = env.unwrapped.physics
    if physics.arm.n_joints != 2 or physics.mode != "kinematic":
        raise ValueError("the pointing policy drives a two-link arm in kinematic mode")
    link = physics.arm.link_lengths[0]  # the bundled arm's links are equal
    elbow_max = physics.arm.joint_ranges[1, 1]

    def policy(obs):
        goal = physics.target()
        radius = np.linalg.norm(goal)
        elbow = min(2 * np.arccos(np.clip(radius / (2 * link), 0.0, 1.0)), elbow_max)
        shoulder = np.arctan2(goal[1], goal[0]) - elbow / 2
        error = np.array([shoulder, elbow]) - physics.joint_angles()
        error[0] = (error[0] + np.pi) % (2 * np.pi) - np.pi
        return np.clip(error / physics.control_dt, -1.0, 1.0).astype(np.float32)  # angle += action * dt

    return policy


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.0f}%"


def _cm(x) -> str:
    return "–" if x is None else f"{100 * x:.2f}"


@reports_errors
def main(argv=None) -> int:
    ignore_gl_setting()  # before MuJoCo is imported: nothing here renders
    parser = OneLineParser(prog="python -m benchmarks.probes.unreachable", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", nargs="+", default=[], help="run directories or checkpoint files")
    parser.add_argument("--pointing", action="store_true",
                        help="add a row for the analytic 2-link pointing policy (inverse kinematics), the reference")
    parser.add_argument("--episodes", type=positive_int, default=200, help="square goals per policy (default 200)")
    args = parser.parse_args(argv)
    if not args.checkpoint and not args.pointing:
        parser.error("give --checkpoint RUN_DIR ... and/or --pointing")
    from arm_mj.run.policy import load_policy
    from arm_mj.env.gym_env import make_env

    print("| checkpoint | unreachable goal points (beyond R / in the hole) | success on reachable | "
          "success on unreachable (square partly in reach) | excess distance on unreachable, median / 90th pct (cm) |")
    print("|---|---:|---:|---:|---:|")
    for path in args.checkpoint:
        policy, env, cfg = load_policy(path)
        if cfg.goal_mode != "square":
            env.close()
            env = make_env(cfg.model, cfg.mode, goal_mode="square")
            path = f"{path} (trained on {cfg.goal_mode} goals)"
        _row(path, analyse(env, policy, args.episodes))
        env.close()
    if args.pointing:
        env = make_env("two_link", "kinematic", goal_mode="square")
        _row("analytic pointing policy, two_link kinematic", analyse(env, pointing_policy(env), args.episodes))
        env.close()
    return 0


def _row(name: str, r: dict) -> None:
    print(f"| {name} | {_pct(r['unreachable_share'])} ({_pct(r['beyond_reach_share'])} / "
          f"{_pct(r['inside_hole_share'])}) | {_pct(r['success_on_reachable'])} | {_pct(r['success_on_unreachable'])} | "
          f"{_cm(r['unreachable_excess_distance_median_m'])} / {_cm(r['unreachable_excess_distance_p90_m'])} |",
          flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
