"""Where held-out failures start: the evaluations of several runs of one arm, split by the
pose each held-out episode starts from.

    python -m benchmarks.probes.failure_starts EVAL.json [EVAL.json ...] [--dls]

Each EVAL.json is what `python -m arm_mj.evaluate --checkpoint RUN --episodes N --out EVAL.json`
wrote, all for the same arm, mode and N. Episode i starts from the pose and goal that
reset(seed=EVAL_SEED + i) draws, the same for every run, so a goal can be counted over runs.
A start is "curled" when every limited joint is bent the same way: the arm lies wound up
with its finger near the base, and must unwind before it can reach out. Printed: each run's
failures on curled starts and on the rest, how many runs fail each goal, and the start
reach (the finger's distance from the base) of the goals most runs fail beside that of
the goals none fails. `--dls` adds the damped least-squares IK reference
(arm_mj.reference.dls_policy) through the same env, as one more row that learned nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from arm_mj.render.gl import ignore_gl_setting
from arm_mj.run.cli_support import OneLineParser, reports_errors
from arm_mj.run.heldout import EVAL_SEED
from benchmarks.evaluations import read_evaluation

FOLDED_REACH = 0.4
"""a start is folded when its finger lies within this share of the arm's reach R of the base"""
FAR_GOAL = 0.5
"""a goal is far when it lies more than this share of R from the base"""


@dataclasses.dataclass
class Starts:
    reach: np.ndarray
    """(N,) the finger's distance from the base at the start, metres"""
    curled: np.ndarray
    """(N,) every limited joint bent the same way at the start"""
    goal_radius: np.ndarray
    """(N,) the goal's distance from the base, metres"""
    arm_reach: float
    """R, the arm's reach (the sum of its link lengths), metres"""

    @property
    def folded(self) -> np.ndarray:
        return self.reach < FOLDED_REACH * self.arm_reach

    @property
    def far_goal(self) -> np.ndarray:
        return self.goal_radius > FAR_GOAL * self.arm_reach


def held_out_starts(model: str, mode: str, goal_mode: str, episodes: int) -> Starts:
    from arm_mj.env.gym_env import make_env

    env = make_env(model, mode, goal_mode=goal_mode)
    physics = env.unwrapped.physics
    limited = np.isfinite(physics.arm.joint_ranges[:, 1])
    reach, curled, goal_radius = [], [], []
    try:
        for i in range(episodes):
            env.reset(seed=EVAL_SEED + i)
            bends = np.sign(physics.joint_angles()[limited])
            curled.append(bool(abs(bends.sum()) == limited.sum()))
            # Both relative to the base already (ArmPhysics.finger, .target).
            reach.append(float(np.linalg.norm(physics.finger())))
            goal_radius.append(float(np.linalg.norm(physics.target())))
        arm_reach = float(env.unwrapped.task.reach)
    finally:
        env.close()
    return Starts(np.array(reach), np.array(curled), np.array(goal_radius), arm_reach)


def read_failures(paths) -> tuple[dict, dict[str, np.ndarray]]:
    """The shared (model, mode, goal_mode, episodes) of the evaluations and each one's failed episodes."""
    failures, setting = {}, None
    for path in paths:
        report = read_evaluation(path)
        this = {k: report[k] for k in ("model", "mode", "goal_mode", "episodes")}
        if setting is None:
            setting = this
        elif this != setting:
            raise ValueError(f"{path} evaluated {this}, but {paths[0]} evaluated {setting}: give evaluations of "
                             "one arm, mode and goal count")
        failures[Path(path).stem] = np.array([not e["success"] for e in report["episodes_detail"]])
    return setting, failures


def dls_failures(setting: dict) -> np.ndarray:
    from arm_mj.env.gym_env import make_env
    from arm_mj.run.heldout import evaluate
    from arm_mj.reference import dls_policy

    env = make_env(setting["model"], setting["mode"], goal_mode=setting["goal_mode"])
    try:
        _, results = evaluate(env, dls_policy(env), setting["episodes"])
    finally:
        env.close()
    return np.array([not r.success for r in results])


def _count_and_share(failed: np.ndarray) -> str:
    # A 2-link arm has one limited joint, so every start counts as curled and the other group is empty.
    return f"{failed.sum()} ({failed.mean():.1%})" if failed.size else "0 (no such start)"


def report(failures: dict[str, np.ndarray], starts: Starts) -> list[str]:
    curled = starts.curled
    lines = [f"| run | failures | on curled starts ({curled.sum()} of {curled.size}) | on the other starts "
             f"({(~curled).sum()}) |", "|---|---:|---:|---:|"]
    for name, failed in failures.items():
        lines.append(f"| {name} | {failed.sum()} | {_count_and_share(failed[curled])} "
                     f"| {_count_and_share(failed[~curled])} |")
    learned = {k: v for k, v in failures.items() if k != "DLS IK"}
    count = np.sum(list(learned.values()), axis=0)
    runs = len(learned)
    lines.append("")
    lines.append(f"goals failed by k of the {runs} runs: "
                 + ", ".join(f"{k}: {(count == k).sum()}" for k in range(runs + 1)))
    most = count * 2 >= runs
    none = count == 0
    if most.any() and none.any():
        lines.append(f"start reach: {starts.reach[most].mean():.3f} m on the {most.sum()} goals half the runs or more "
                     f"fail, {starts.reach[none].mean():.3f} m on the {none.sum()} goals none fails; curled starts "
                     f"{curled[most].mean():.0%} and {curled[none].mean():.0%} of them ({curled.mean():.0%} of all)")
    lines += ["", *folded_report(failures, starts)]
    if "DLS IK" in failures:
        dls = failures["DLS IK"]
        lines.append(f"DLS IK fails {dls.sum()} goals: {(dls & most).sum()} of them among those half the runs or more "
                     f"fail, {(dls & none).sum()} among those none fails")
    return lines


def folded_report(failures: dict[str, np.ndarray], starts: Starts) -> list[str]:
    """Each run's failures on folded and open starts, by far and near goals."""
    groups = [(f"{start} start, {goal} goal", s & g)
              for start, s in (("folded", starts.folded), ("open", ~starts.folded))
              for goal, g in (("far", starts.far_goal), ("near", ~starts.far_goal))]
    lines = [f"folded: the finger within {FOLDED_REACH:g} R of the base at the start; far: the goal beyond "
             f"{FAR_GOAL:g} R (R = {starts.arm_reach:g} m)", "",
             "| run | " + " | ".join(f"{name} ({mask.sum()})" for name, mask in groups) + " |",
             "|---|" + "---:|" * len(groups)]
    for name, failed in failures.items():
        lines.append(f"| {name} | " + " | ".join(_count_and_share(failed[mask]) for _, mask in groups) + " |")
    return lines


@reports_errors
def main(argv=None) -> int:
    ignore_gl_setting()  # before MuJoCo is imported: nothing here renders
    parser = OneLineParser(prog="python -m benchmarks.probes.failure_starts", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("evaluations", nargs="+", help="arm_mj.evaluate --out files, one arm, mode and goal count")
    parser.add_argument("--dls", action="store_true", help="add the DLS IK reference's failures as a row")
    args = parser.parse_args(argv)
    setting, failures = read_failures(args.evaluations)
    if args.dls:
        failures["DLS IK"] = dls_failures(setting)
    starts = held_out_starts(setting["model"], setting["mode"], setting["goal_mode"], setting["episodes"])
    print(f"{setting['model']} {setting['mode']}, {setting['episodes']} held-out goals")
    print("\n".join(report(failures, starts)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
