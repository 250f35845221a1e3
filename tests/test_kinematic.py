"""MuJoCo's kinematics against the tutorial's trigonometry (arm_mj.kinematic)."""

import mujoco
import numpy as np
import pytest

from arm_mj.env import dm_environment as environment
from arm_mj.env.kinematic import KinematicArm, forward_kinematics
from arm_mj.env.models import load_arm
from arm_mj.env.physics import ArmPhysics


@pytest.mark.parametrize("name", ["two_link", "three_link"])
def test_mujoco_joint_points_equal_the_seeds_trigonometry(name):
    arm = load_arm(name, "kinematic")
    physics = ArmPhysics.from_arm(arm)
    rng = np.random.default_rng(0)
    # Limited joints over their range; the unlimited shoulder over two full turns.
    ranges = np.clip(arm.joint_ranges, -2 * np.pi, 2 * np.pi)
    angles = rng.uniform(ranges[:, 0], ranges[:, 1], size=(1000, arm.n_joints))
    expected = forward_kinematics(angles, arm.link_lengths)
    for q, points in zip(angles, expected):
        physics.set_joint_angles(q)
        mujoco.mj_kinematics(physics.model.ptr, physics.data.ptr)
        np.testing.assert_allclose(physics.joint_points(), points, rtol=0, atol=1e-9)
        np.testing.assert_allclose(physics.finger(), points[-1], rtol=0, atol=1e-9)


def test_forward_kinematics_is_the_seeds_formula_for_two_links():
    a1, a2 = 0.3, -1.1
    elbow = 0.1 * np.array([np.cos(a1), np.sin(a1)])
    finger = elbow + 0.1 * np.array([np.cos(a1 + a2), np.sin(a1 + a2)])
    np.testing.assert_allclose(forward_kinematics([a1, a2], [0.1, 0.1]), [elbow, finger], atol=1e-15)


@pytest.mark.parametrize("name", ["two_link", "three_link"])
def test_kinematic_mode_moves_as_the_seeds_arm(name):
    env = environment.load(name, "kinematic", seed=3)
    env.reset()
    arm = env.physics.arm
    oracle = KinematicArm(arm.link_lengths, arm.joint_ranges, dt=0.1)
    oracle.angles = env.physics.joint_angles().copy()
    rng = np.random.default_rng(1)
    for _ in range(100):
        action = rng.uniform(-1.5, 1.5, size=arm.n_joints)  # beyond [-1, 1]: both clip
        step = env.step(action)
        points = oracle.step(action)
        np.testing.assert_allclose(env.physics.joint_angles(), oracle.angles, atol=1e-12)
        np.testing.assert_allclose(step.observation["points"], points.ravel() / arm.reach, atol=1e-9)
        if step.last():
            break
