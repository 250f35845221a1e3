"""The planned-pose reference of arm_mj.reference: its poses reach the goal inside the
joint limits, it picks the pose soonest reached, and through the env it holds goals that
trap the finger-straight-at-the-goal reference on a joint stop."""

import csv

import numpy as np
import pytest

from arm_mj.env.gym_env import make_env
from arm_mj.env.kinematic import forward_kinematics
from arm_mj.env.models import load_arm
from arm_mj.run.heldout import evaluate
from arm_mj.reference import STOP_MARGIN, TOLERANCE, dls_policy, joint_moves, plan, planned_policy, solve_poses
from benchmarks.n_links import reference_markdown, reference_rows


def test_solved_poses_put_the_finger_on_the_goal_inside_the_stops():
    arm = load_arm("five_link", "kinematic")
    ranges = arm.joint_ranges
    low, high = ranges[:, 0] + STOP_MARGIN, ranges[:, 1] - STOP_MARGIN
    rng = np.random.default_rng(0)
    goal = np.array([0.12, -0.21])
    starts = rng.uniform(np.where(np.isinf(low), -np.pi, low), np.where(np.isinf(high), np.pi, high), (32, 5))
    poses, converged = solve_poses(goal, arm.link_lengths, low, high, starts)
    assert converged.sum() >= 16
    fingers = forward_kinematics(poses[converged], arm.link_lengths)[:, -1]
    assert np.linalg.norm(fingers - goal, axis=-1).max() < TOLERANCE
    inner = poses[converged][:, 1:]
    assert (inner >= ranges[1:, 0] + STOP_MARGIN - 1e-12).all() and (inner <= ranges[1:, 1] - STOP_MARGIN + 1e-12).all()
    assert np.abs(poses[:, 0]).max() <= np.pi  # the free shoulder is wrapped


def test_the_plan_keeps_the_pose_the_arm_is_in_when_it_already_reaches_the_goal():
    arm = load_arm("two_link", "kinematic")
    elbow_up = np.array([0.3, 1.2])
    goal = forward_kinematics(elbow_up, arm.link_lengths)[-1]
    # Two poses reach it, elbow up and elbow down; from elbow up the plan must not swing over.
    pose = plan(goal, elbow_up, arm.link_lengths, arm.joint_ranges, np.random.default_rng(0))
    np.testing.assert_allclose(pose, elbow_up, atol=1e-3)
    elbow_down = np.array([0.3 + 1.2, -1.2])
    np.testing.assert_allclose(forward_kinematics(elbow_down, arm.link_lengths)[-1], goal, atol=1e-12)
    pose = plan(goal, elbow_down, arm.link_lengths, arm.joint_ranges, np.random.default_rng(0))
    np.testing.assert_allclose(pose, elbow_down, atol=1e-3)


def test_the_shoulder_turns_the_short_way_round():
    moves = joint_moves(np.array([[3.0, 0.5]]), np.array([-3.0, 0.2]), np.array([True, False]))
    np.testing.assert_allclose(moves, [[6.0 - 2 * np.pi, 0.3]])


@pytest.mark.parametrize("mode", ["kinematic", "torque"])
def test_the_plan_holds_every_goal_where_the_finger_straight_at_it_ends_on_a_stop(mode):
    env = make_env("four_link", mode)
    dls, _ = evaluate(env, dls_policy(env), 30)
    planned, _ = evaluate(env, planned_policy(env), 30)
    env.close()
    # On these 30 held-out goals DLS IK ends with a joint on its stop twice (seen: 2 of 30 in both modes).
    assert dls["failures_ended_at_joint_limit"] >= 1
    assert planned["success_rate"] == 1.0 and planned["failures_ended_at_joint_limit"] == 0


def test_the_reference_table_has_both_references_per_arm():
    rows = reference_rows([2], ["kinematic"], 3)
    assert [r["reference"] for r in rows] == ["DLS IK", "planned pose"]
    text = reference_markdown(rows)
    assert "| 2 links kinematic | planned pose | 3 | 100.0% |" in text


def test_reference_only_writes_both_rows_and_trains_nothing(tmp_path, capsys):
    from benchmarks import n_links

    out = tmp_path / "refs"
    assert n_links.main(["--links", "2", "--modes", "torque", "--reference-only", "--reference-episodes", "2",
                         "--out", str(out)]) == 0
    with (out / "reference.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["row"], r["reference"], r["episodes"]) for r in rows] == [
        ("2 links torque", "DLS IK", "2"), ("2 links torque", "planned pose", "2")]
    assert sorted(p.name for p in out.iterdir()) == ["reference.csv"]
    assert "| 2 links torque | planned pose | 2 | 100.0% |" in capsys.readouterr().out


def test_a_goal_at_the_inner_edge_is_planned_with_the_elbow_on_its_stop():
    arm = load_arm("two_link", "kinematic")
    stop = arm.joint_ranges[1, 1]
    # Inside STOP_MARGIN of the stop: no pose keeps the margin, the stop itself reaches it.
    goal = forward_kinematics([0.4, stop - STOP_MARGIN / 4], arm.link_lengths)[-1]
    pose = plan(goal, np.array([0.0, 0.0]), arm.link_lengths, arm.joint_ranges, np.random.default_rng(0))
    assert pose is not None and abs(pose[1]) > stop - STOP_MARGIN
    np.testing.assert_allclose(forward_kinematics(pose, arm.link_lengths)[-1], goal, atol=TOLERANCE)


def test_an_episode_plans_the_same_whatever_ran_before():
    env = make_env("three_link", "torque")
    fresh, _ = evaluate(env, planned_policy(env), 3)
    shared = planned_policy(env)
    evaluate(env, shared, 5)  # other goals first
    again, _ = evaluate(env, shared, 3)
    env.close()
    assert again == fresh


def test_the_figure_draws_both_references_beside_the_learners(tmp_path):
    from unittest import mock

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from benchmarks import n_links

    table = [{"row": f"{n} links torque", "success_iqm": s, "success_iqm_low": s - 0.05, "success_iqm_high": s + 0.03,
              "median_steps_to_success": 62.0} for n, s in ((2, 0.97), (3, 0.92), (4, 0.88))]
    reference = [{"row": f"{n} links torque", "links": n, "mode": "torque", "reference": name, "success_rate": s,
                  "median_steps_to_success": 60.0}
                 for n in (2, 3, 4) for name, s in (("DLS IK", 1.0 - 0.04 * (n - 2)), ("planned pose", 1.0))]
    closed = []
    with mock.patch.object(plt, "close", side_effect=closed.append):
        n_links.plot(table, reference, tmp_path / "n.png")
    (figure,) = closed
    for axes in figure.axes:  # the success panel and the steps panel
        lines = {line.get_label(): line for line in axes.get_lines()}
        assert lines["planned pose torque"].get_linestyle() == ":" and lines["DLS IK torque"].get_linestyle() == "--"
    success = {line.get_label(): list(line.get_ydata()) for line in figure.axes[0].get_lines()}
    assert success["planned pose torque"] == [100.0, 100.0, 100.0] and success["DLS IK torque"] == [100.0, 96.0, 92.0]
    assert (tmp_path / "n.png").stat().st_size > 10_000
    plt.close(figure)


def test_the_probe_prints_both_references_and_the_trapped_goals_the_plan_holds(capsys):
    from benchmarks.probes import joint_space_plan

    summaries, trapped, held = joint_space_plan.compare("two_link", "kinematic", 3)
    assert list(summaries) == ["DLS IK", "planned pose"] and summaries["planned pose"]["success_rate"] == 1.0
    assert 0 <= held <= trapped <= 3
    assert joint_space_plan.main(["--model", "two_link", "--mode", "kinematic", "--episodes", "3"]) == 0
    out = capsys.readouterr().out
    assert "| planned pose | 100.0% |" in out
    assert f"the planned pose holds {held} of the {trapped} goals DLS IK misses with a joint on its stop" in out
