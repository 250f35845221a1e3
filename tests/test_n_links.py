"""Arms of 2 to 8 links from arm_mj.env.generate: they match the hand-written files,
their dynamics stay sensible as n grows, and every interface takes them by name."""

import itertools

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import arm_mj  # noqa: F401  (registers the ids)
from arm_mj.env import dm_environment as environment
from arm_mj.env import generate
from arm_mj.env.gym_env import make_env
from arm_mj.env.models import MODES, ModelError, arm_from_spec, load_arm
from arm_mj.env.physics import ArmPhysics
from arm_mj.env.registration import ARMS, LINKS

ALL_LINKS = range(generate.MIN_LINKS, generate.MAX_LINKS + 1)
EVERY_ARM_MODE = list(itertools.product(ALL_LINKS, MODES))
IDS = [f"{n}-{mode}" for n, mode in EVERY_ARM_MODE]


@pytest.mark.parametrize("n", [2, 3])
def test_generated_arm_has_the_bundled_files_kinematics(n):
    bundled = load_arm(generate.model_name(n), "kinematic").model
    built = arm_from_spec(generate.arm_spec(n), "kinematic").model
    rng = np.random.default_rng(n)
    a, b = mujoco.MjData(bundled), mujoco.MjData(built)
    for _ in range(50):
        a.qpos[:] = b.qpos[:] = rng.uniform(-2.7, 2.7, size=n)
        mujoco.mj_kinematics(bundled, a)
        mujoco.mj_kinematics(built, b)
        np.testing.assert_allclose(b.xanchor, a.xanchor, atol=1e-12)
        np.testing.assert_allclose(b.site_xpos, a.site_xpos, atol=1e-12)
    assert [built.joint(i).name for i in range(n)] == [bundled.joint(i).name for i in range(n)]
    np.testing.assert_array_equal(built.jnt_range, bundled.jnt_range)


@pytest.mark.parametrize("n, mode", list(itertools.product([2, 3], MODES)))
def test_generated_arm_follows_the_bundled_files_trajectory(n, mode):
    bundled = ArmPhysics.from_arm(load_arm(generate.model_name(n), mode))
    built = ArmPhysics.from_arm(arm_from_spec(generate.arm_spec(n), mode))
    rng = np.random.default_rng(7)
    for physics in (bundled, built):
        physics.set_joint_angles(np.linspace(-1.0, 1.0, n))
        physics.forward()
    for _ in range(100):
        action = rng.uniform(-1, 1, size=n)
        for physics in (bundled, built):
            physics.set_action(action)
            physics.step(20 if mode != "kinematic" else 1)
        np.testing.assert_allclose(built.joint_angles(), bundled.joint_angles(), atol=1e-12)
        np.testing.assert_allclose(built.finger(), bundled.finger(), atol=1e-12)
    assert not np.allclose(bundled.joint_angles(), np.linspace(-1.0, 1.0, n))  # the arms moved


def _slowest_mode(arm) -> float:
    """The longest time constant (s) of the damped arm, stretched, no command: the
    eigenvalues of M^-1 B, mass matrix M (armature included), joint damping B."""
    m = arm.model
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, data, mass)
    return float(1 / np.linalg.eigvals(np.linalg.solve(mass, np.diag(m.dof_damping))).real.min())


@pytest.mark.parametrize("n", ALL_LINKS)
def test_every_arm_brakes_about_as_fast_as_the_three_link_arm_and_keeps_its_top_speed(n):
    arm = load_arm(generate.model_name(n), "torque")
    assert _slowest_mode(arm) <= 1.25 * _slowest_mode(load_arm("three_link", "torque"))
    m = arm.model
    # Full torque against the damping: 1.5 rad/s at every joint of every arm (assets/README.md).
    np.testing.assert_allclose(m.actuator_gear[:, 0] / m.dof_damping, 1.5, rtol=1e-2)
    if n >= 4:
        # The scaling is what makes it so: the bundled numbers unscaled brake far slower.
        assert _slowest_mode(arm) < 0.8 * _slowest_mode(arm_from_spec(_unscaled(n), "torque"))
        assert m.dof_damping[0] > 2.5 * m.dof_damping[-1]


def _unscaled(n):
    return generate._unscaled_spec(n, np.full(n, generate.LINK_LENGTH), generate.model_name(n))


@pytest.mark.parametrize("n, mode", [(n, m) for n, m in EVERY_ARM_MODE if m != "kinematic"], ids=[i for i in IDS if "kinematic" not in i])
def test_a_zero_command_stops_the_arm_within_one_control_step(n, mode):
    env = environment.load(generate.model_name(n), mode, seed=0, hold_steps=10_000)
    env.reset()
    env.physics.set_joint_angles(np.linspace(0.3, -0.3, n))
    for _ in range(5):
        env.step(np.ones(n))
    env.step(np.zeros(n))
    # As the bundled 3-link arm does: over 95% of the full-command speed (1.5 rad/s) is gone
    # within the zero-command step, and the next one moves a joint by under 2 mrad.
    assert np.abs(env.physics.joint_velocities()).max() < 0.05 * 1.5
    before = env.physics.joint_angles().copy()
    env.step(np.zeros(n))
    assert np.abs(env.physics.joint_angles() - before).max() < 2e-3


@pytest.mark.parametrize("n, mode", EVERY_ARM_MODE, ids=IDS)
def test_a_simulated_minute_of_random_actions_raises_no_warning_and_the_stops_hold(n, mode):
    env = environment.load(generate.model_name(n), mode, seed=0)
    env.reset()
    rng = np.random.default_rng(n)
    limits = env.physics.arm.joint_ranges
    shoulder_turned = 0.0
    for step_index in range(600):
        # Bursts of one sign, so the arm presses into its stops and the shoulder winds.
        action = np.sign(rng.uniform(-1, 1, size=n)) if step_index % 20 < 10 else np.ones(n)
        before = env.physics.joint_angles()[0]
        step = env.step(action)
        assert not env.physics.diverged
        angles = env.physics.joint_angles()
        shoulder_turned += abs(np.angle(np.exp(1j * (angles[0] - before))))
        # The inner stops (160 degrees) hold: a dynamic arm sinks into them only by
        # MuJoCo's soft-constraint margin.
        assert np.all(np.abs(angles[1:]) <= limits[1:, 1] + 0.02), angles
        if step.last():
            assert env.physics.data.warning.number.sum() == 0
            env.reset()
    assert env.physics.data.warning.number.sum() == 0
    assert shoulder_turned > 2 * np.pi  # the shoulder has no stop


@pytest.mark.parametrize("prefix", list(ARMS))
def test_every_arm_is_registered_with_the_seeds_observation_and_time_limit(prefix):
    n = LINKS[ARMS[prefix]]
    for mode_name, velocities in (("Kinematic", 0), ("Torque", n)):
        env = gym.make(f"arm_mj/{prefix}{mode_name}-v0")
        obs, _ = env.reset(seed=0)
        assert obs.shape == (4 * n + 1 + velocities,)
        assert env.action_space.shape == (n,)
        assert env.spec.max_episode_steps == 100 * n
        env.close()


def test_a_five_link_arm_passes_gymnasiums_checker_through_every_door():
    check_env(gym.make("arm_mj/FiveLinkTorque-v0").unwrapped, skip_render_check=True)
    generic = make_env("five_link", "position")  # gym.make("arm_mj/Arm-v0", ...) with the time limit for 5 links
    assert generic.spec.max_episode_steps == 500 and generic.observation_space.shape == (26,)
    vector = gym.make_vec("arm_mj/FiveLinkKinematic-v0", num_envs=3)
    single = gym.make("arm_mj/FiveLinkKinematic-v0")
    batch, _ = vector.reset(seed=4)
    first, _ = single.reset(seed=4)
    np.testing.assert_allclose(batch[0], first, atol=1e-12)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(20, 3, 5))
    for action in actions:
        batch, *_ = vector.step(action)
        first, *_ = single.step(action[0])
    np.testing.assert_allclose(batch[0], first, atol=1e-12)
    for env in (generic, vector, single):
        env.close()


def test_random_goals_fill_the_reachable_disc_of_an_eight_link_arm():
    env = environment.load("eight_link", "kinematic", seed=0)
    radii = []
    for _ in range(400):
        env.reset()
        radii.append(np.linalg.norm(env.physics.target()[:2]))
    radii = np.array(radii)
    assert radii.max() <= 0.8 and radii.min() >= 0.0
    # Area-uniform: r^2 / R^2 is uniform, so half the goals lie beyond R / sqrt(2).
    assert abs(np.mean(radii > 0.8 / np.sqrt(2)) - 0.5) < 0.08


def test_custom_link_lengths_are_measured_back_and_a_written_file_compiles_the_same(tmp_path):
    lengths = [0.2, 0.15, 0.1, 0.05]
    path = generate.write_arm(tmp_path / "my_arm.xml", 4, lengths)
    from_file = load_arm(path, "position")
    from_spec = arm_from_spec(generate.arm_spec(4, lengths), "position")
    np.testing.assert_allclose(from_file.link_lengths, lengths, atol=1e-12)
    for field in ("dof_damping", "dof_armature", "actuator_gainprm", "actuator_biasprm", "actuator_forcerange"):
        np.testing.assert_allclose(getattr(from_file.model, field), getattr(from_spec.model, field), rtol=1e-5)
    assert from_file.model.cam_pos[0, 2] == pytest.approx(1.2 * 0.5 / np.tan(np.radians(22.5)), rel=1e-2)


@pytest.mark.parametrize("n, lengths, message", [
    (1, None, "2 to 8 links"), (9, None, "2 to 8 links"), (3, [0.1, 0.1], "3 link lengths"),
    (2, [0.1, -0.1], "positive"), (2, [0.1, float("nan")], "positive"),
])
def test_bad_generator_input_says_what(n, lengths, message):
    with pytest.raises(ValueError, match=message):
        generate.arm_spec(n, lengths)


def test_a_missing_generated_name_is_refused_with_the_list():
    with pytest.raises(ModelError, match="eight_link"):
        load_arm("nine_link")
