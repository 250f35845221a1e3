"""benchmarks.probes.failure_starts: held-out failures split by the pose each episode starts from."""
from __future__ import annotations

import json

import numpy as np
import pytest

from arm_mj.env.gym_env import make_env
from arm_mj.env.kinematic import forward_kinematics
from arm_mj.run.heldout import EVAL_SEED
from benchmarks.probes import failure_starts


def _evaluation(path, failed, model="three_link", mode="kinematic"):
    detail = [{"success": not f} for f in failed]
    path.write_text(json.dumps({"model": model, "mode": mode, "goal_mode": "random", "episodes": len(failed),
                                "episodes_detail": detail}))
    return str(path)


def test_the_starts_are_the_held_out_poses():
    starts = failure_starts.held_out_starts("three_link", "kinematic", "random", 12)
    env = make_env("three_link", "kinematic")
    lengths = env.unwrapped.physics.arm.link_lengths
    for i in range(12):
        env.reset(seed=EVAL_SEED + i)
        angles = env.unwrapped.physics.joint_angles()
        assert starts.reach[i] == pytest.approx(np.linalg.norm(forward_kinematics(angles, lengths)[-1]), abs=1e-9)
        assert starts.curled[i] == (angles[1] * angles[2] > 0)  # the two elbows bent the same way
        goal = env.unwrapped.task.finger_to_goal(env.unwrapped.physics) + forward_kinematics(angles, lengths)[-1]
        assert starts.goal_radius[i] == pytest.approx(np.linalg.norm(goal), abs=1e-9)
    env.close()
    assert 0 < starts.curled.sum() < 12
    # One limited joint is always "bent the same way".
    assert failure_starts.held_out_starts("two_link", "kinematic", "random", 5).curled.all()


def test_the_report_counts_failures_by_start_and_by_goal(tmp_path, capsys):
    starts = failure_starts.held_out_starts("three_link", "kinematic", "random", 12)
    on_curled = _evaluation(tmp_path / "a.json", starts.curled)
    one_goal = _evaluation(tmp_path / "b.json", np.arange(12) == 0)
    assert failure_starts.main([on_curled, one_goal]) == 0
    out = capsys.readouterr().out
    k = int(starts.curled.sum())
    assert f"| a | {k} | {k} (100.0%) | 0 (0.0%) |" in out
    # Goal 0 fails in b, and in a too if it starts curled.
    per_goal = starts.curled.astype(int) + (np.arange(12) == 0)
    expected = ", ".join(f"{n}: {(per_goal == n).sum()}" for n in range(3))
    assert f"goals failed by k of the 2 runs: {expected}" in out


def test_the_second_table_splits_failures_by_folded_start_and_far_goal(tmp_path, capsys):
    starts = failure_starts.held_out_starts("four_link", "kinematic", "random", 40)
    folded = starts.reach < 0.4 * 0.4  # the 4-link arm reaches 0.4 m
    far = starts.goal_radius > 0.5 * 0.4
    assert 0 < folded.sum() < 40 and 0 < far.sum() < 40
    hard = folded & far
    path = _evaluation(tmp_path / "r.json", hard, model="four_link")
    assert failure_starts.main([path]) == 0
    out = capsys.readouterr().out
    counts = [hard.sum(), (folded & ~far).sum(), (~folded & far).sum(), (~folded & ~far).sum()]
    assert (f"| folded start, far goal ({counts[0]}) | folded start, near goal ({counts[1]}) | "
            f"open start, far goal ({counts[2]}) | open start, near goal ({counts[3]}) |") in out
    assert f"| r | {counts[0]} (100.0%) | 0 (0.0%) | 0 (0.0%) | 0 (0.0%) |" in out


def test_evaluations_of_different_arms_are_refused(tmp_path, capsys):
    a = _evaluation(tmp_path / "a.json", [False] * 4)
    b = _evaluation(tmp_path / "b.json", [False] * 4, model="four_link")
    assert failure_starts.main([a, b]) == 2
    assert "give evaluations of one arm, mode and goal count" in capsys.readouterr().err


@pytest.mark.parametrize("content, message", [
    (None, "no such file"),
    ("{not json", "is not a readable JSON file"),
    (json.dumps({"model": "three_link", "mode": "kinematic", "goal_mode": "random", "episodes": 4}),
     "has no episodes_detail"),
    (json.dumps([1, 2]), "has no model, mode"),
])
def test_a_file_that_is_not_an_evaluation_gets_an_exit_naming_it(tmp_path, capsys, content, message):
    path = tmp_path / "eval.json"
    if content is not None:
        path.write_text(content)
    assert failure_starts.main([str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err
    assert "arm_mj.evaluate --checkpoint RUN --out FILE" in err


def test_an_arm_whose_every_start_is_curled_reports_no_share_for_the_others(tmp_path, capsys):
    path = _evaluation(tmp_path / "two.json", [True, False, False, False, True], model="two_link")
    assert failure_starts.main([path]) == 0
    out = capsys.readouterr().out
    assert "| two | 2 | 2 (40.0%) | 0 (no such start) |" in out
    assert "nan" not in out
