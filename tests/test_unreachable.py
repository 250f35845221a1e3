"""The unreachable-goal report against an analytic pointing policy and a do-nothing one."""

import numpy as np
import pytest

from arm_mj.env.gym_env import make_env
from benchmarks.probes.unreachable import analyse, pointing_policy


@pytest.fixture
def env():
    env = make_env("two_link", "kinematic", goal_mode="square")
    yield env
    env.close()


def test_a_pointing_arm_has_no_excess_distance_and_holds_every_reachable_goal(env):
    report = analyse(env, pointing_policy(env), episodes=40)
    assert 0.1 < report["unreachable_share"] < 0.4  # 1 - pi/4 beyond R, plus the small hole
    assert report["unreachable_share"] == pytest.approx(report["beyond_reach_share"] + report["inside_hole_share"])
    assert report["success_on_reachable"] == 1.0
    assert 0.0 < report["success_on_unreachable"] < 1.0  # squares just beyond R are still touched
    assert abs(report["unreachable_excess_distance_median_m"]) < 1e-3
    assert abs(report["unreachable_excess_distance_p90_m"]) < 1e-3


def test_an_arm_that_does_nothing_is_far_from_the_closest_reachable_point(env):
    report = analyse(env, lambda obs: np.zeros(2, np.float32), episodes=40)
    assert report["success_on_reachable"] < 0.2
    assert report["unreachable_excess_distance_median_m"] > 0.02
