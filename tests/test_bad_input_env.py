"""Bad input to the env APIs (the Gymnasium env, the vector env, dm_env) and to model files: each
is a ValueError or TypeError with one sentence naming the fix, never a traceback from deep inside
and never a silent change."""

import math
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import arm_mj
from arm_mj.env import dm_environment
from arm_mj.env.gym_env import make_env, make_vector_env
from arm_mj.env.models import ModelError, load_arm

DATA = Path(__file__).resolve().parent / "data"
USER_ARM = DATA / "users_four_link.xml"


def _one_sentence(err) -> str:
    text = str(err.value)
    assert "\n" not in text and "Traceback" not in text
    return text


@pytest.fixture(scope="module")
def single():
    return gym.make("arm_mj/TwoLinkTorque-v0")


@pytest.fixture(scope="module")
def vector():
    return gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=2)


# --- reset options -------------------------------------------------------------------------------

BAD_OPTIONS = [
    ({"goals": (0.1, 0.0)}, r"unknown reset option\(s\) 'goals': the keys are 'joint_angles', 'goal'"),
    ({"joint_angle": [0.0, 0.0]}, r"unknown reset option\(s\) 'joint_angle'"),
    ({"joint_angles": [0.0]}, r"options\['joint_angles'\] has shape \(1,\), expected \(2,\): pass one angle per joint"),
    ({"joint_angles": [0.0, 0.0, 0.0]}, r"has shape \(3,\), expected \(2,\)"),
    ({"joint_angles": 0.3}, r"options\['joint_angles'\] has shape \(\), expected \(2,\)"),  # no broadcast
    ({"goal": (0.1, 0.0, 0.0)}, r"options\['goal'\] has shape \(3,\), expected \(2,\): pass \(x, y\) in metres"),
    ({"goal": "here"}, r"options\['goal'\] has a value of another kind, expected \(2,\)"),
    ({"goal": (math.nan, 0.0)}, r"options\['goal'\] = \[nan, 0.0\] contains NaN or infinity: pass finite numbers"),
    ({"joint_angles": [0.0, math.inf]}, r"options\['joint_angles'\] = \[0.0, inf\] contains NaN or infinity"),
    ({"joint_angles": [0.0, 3.0]}, r"options\['joint_angles'\]\[1\] = 3 rad is outside joint elbow's range "
                                   r"\[-2.79, 2.79\] rad: pass an angle inside it"),
    ({"joint_angles": [0.0, -2.8]}, r"options\['joint_angles'\]\[1\] = -2.8 rad is outside"),
    ([("goal", (0.1, 0.0))], "options must be a dict, got list"),
]


@pytest.mark.parametrize("options, message", BAD_OPTIONS)
def test_single_env_refuses_bad_reset_options(single, options, message):
    with pytest.raises(ValueError, match=message) as err:
        single.reset(seed=0, options=options)
    _one_sentence(err)


@pytest.mark.parametrize("options, message", BAD_OPTIONS)
def test_vector_env_refuses_bad_reset_options(vector, options, message):
    with pytest.raises(ValueError, match=message) as err:
        vector.reset(seed=0, options=options)
    _one_sentence(err)


def test_good_reset_options_still_place_the_arm(single):
    obs, info = single.reset(seed=0, options={"joint_angles": [0.0, 0.0], "goal": (0.19, 0.01)})
    np.testing.assert_allclose(obs[:4], [0.5, 0.0, 1.0, 0.0], atol=1e-15)
    assert info["on_goal"]
    # A free joint (the shoulder) takes any finite angle.
    single.reset(seed=0, options={"joint_angles": [10.0, 0.0]})
    np.testing.assert_allclose(single.unwrapped.physics.joint_angles(), [10.0, 0.0])


# --- seeds ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [1.5, "abc", True, -1, [0, 1.5]])
def test_vector_env_refuses_a_seed_that_is_not_a_whole_number(vector, seed):
    with pytest.raises(ValueError, match=r"seed(\[1\])? must be a whole number >= 0 or None") as err:
        vector.reset(seed=seed)
    _one_sentence(err)


@pytest.mark.parametrize("seed", [1.5, "abc", -1])
def test_single_env_refuses_a_seed_that_is_not_a_whole_number(single, seed):
    with pytest.raises(ValueError, match="seed must be a whole number >= 0 or None"):
        single.reset(seed=seed)


@pytest.mark.parametrize("seed", ["abc", 1.5, -2, True])
def test_dm_env_load_refuses_a_bad_seed(seed):
    with pytest.raises(ValueError, match=f"seed must be a whole number >= 0 or None, got {re.escape(repr(seed))}"):
        dm_environment.load(seed=seed)


def test_whole_number_seeds_of_numpy_types_are_accepted():
    env = dm_environment.load(seed=np.int64(3))
    assert env.reset().first()


# --- argument types and values -------------------------------------------------------------------

@pytest.mark.parametrize("make", [
    lambda **kw: gym.make("arm_mj/TwoLinkTorque-v0", **kw),
    lambda **kw: gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=2, **kw),
    lambda **kw: dm_environment.load("two_link", "torque", **kw),
])
@pytest.mark.parametrize("kwargs, message", [
    (dict(velocities="false"), "velocities must be True, False or None, got 'false': pass a bool, not a string"),
    (dict(velocities=1), "velocities must be True, False or None, got 1"),
    (dict(goal=(0.1, 0.0)), "goal= places a fixed goal, but goal_mode is 'random': pass goal_mode='fixed' with it"),
    (dict(goal_mode="moving", goal=(0.1, 0.0)), "but goal_mode is 'moving'"),
    (dict(goal_size=0.0), "goal_size must be a positive finite number of metres"),
])
def test_env_arguments_of_the_wrong_kind_are_errors(make, kwargs, message):
    with pytest.raises(ValueError, match=message):
        make(**kwargs)


@pytest.mark.parametrize("make", [
    lambda: gym.make("arm_mj/TwoLinkTorque-v0", hold_step=3),
    lambda: dm_environment.load("two_link", "torque", hold_step=3),
    lambda: make_vector_env("two_link", "torque", num_envs=2, hold_step=3),
])
def test_a_misspelt_env_argument_is_named(make):
    with pytest.raises(TypeError, match=r"unknown env argument\(s\) 'hold_step': the env takes goal_mode, .*hold_steps"):
        make()


def test_goal_with_fixed_mode_and_the_default_fixed_goal():
    env = make_env("two_link", "kinematic", goal_mode="fixed", goal=(0.05, 0.1))
    env.reset(seed=0)
    np.testing.assert_allclose(env.unwrapped.physics.target(), (0.05, 0.1))
    env = make_env("two_link", "kinematic", goal_mode="fixed")  # no goal=: the tutorial's
    env.reset(seed=0)
    np.testing.assert_allclose(env.unwrapped.physics.target(), (-0.1, -0.1))


@pytest.mark.parametrize("value", [-3, 0, 2.5, True, "200"])
def test_dm_env_refuses_a_time_limit_that_is_not_a_positive_whole_number(value):
    with pytest.raises(ValueError, match="time_limit_steps must be a whole number of steps >= 1, got"):
        dm_environment.load(time_limit_steps=value)


def test_dm_env_refuses_a_flat_observation_that_is_not_a_bool():
    with pytest.raises(ValueError, match="flat_observation must be True or False, got 'yes'"):
        dm_environment.load(flat_observation="yes")


@pytest.mark.parametrize("name, value", [
    ("nthread", -3), ("nthread", 0), ("nthread", 1.5), ("max_episode_steps", 0), ("max_episode_steps", True),
    ("num_envs", 0), ("num_envs", True), ("num_envs", "4"),
])
def test_vector_env_refuses_bad_counts(name, value):
    from arm_mj.env.vector import ArmReachVectorEnv

    kwargs = {"num_envs": 2, name: value}
    with pytest.raises(ValueError, match=f"{name} must be a whole number >= 1, got {re.escape(repr(value))}"):
        ArmReachVectorEnv(model="two_link", mode="torque", **kwargs)


# --- ids and time limits -------------------------------------------------------------------------

@pytest.mark.parametrize("model, mode, message", [
    ("two_link", "Torque", "unknown mode 'Torque': choose one of kinematic, position, torque"),
    ("Two_link", "torque", r"no id for the arm 'Two_link': the ids name the bundled arms two_link, .*arm_mj/Arm-v0"),
    ("my_arm.xml", "torque", "no id for the arm 'my_arm.xml'"),
])
def test_env_id_names_the_choices(model, mode, message):
    with pytest.raises(ValueError, match=message):
        arm_mj.env_id(model, mode)


@pytest.mark.parametrize("make", [
    lambda: gym.make("arm_mj/TwoLinkTorque-v0", model=str(USER_ARM)),
    lambda: gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=2, model=str(USER_ARM)),
])
def test_a_bundled_id_refuses_an_arm_whose_time_limit_it_does_not_have(make):
    with pytest.raises(ValueError, match=r"has 4 joints, but this id is for 2, with Gymnasium's time limit of 200 "
                                         r"steps: use gym.make\('arm_mj/Arm-v0', .*max_episode_steps=400\)"):
        make()


def test_a_users_arm_gets_100_steps_per_joint():
    assert gym.make("arm_mj/FourLinkTorque-v0", model=str(USER_ARM)).spec.max_episode_steps == 400
    assert gym.make_vec("arm_mj/FourLinkTorque-v0", num_envs=2, model=str(USER_ARM)).unwrapped.max_episode_steps == 400
    assert gym.make_vec("arm_mj/Arm-v0", num_envs=2, model=str(USER_ARM)).unwrapped.max_episode_steps == 400
    assert make_env(str(USER_ARM), "torque").spec.max_episode_steps == 400


# --- model files ---------------------------------------------------------------------------------

def _edited(tmp_path, old, new):
    text = USER_ARM.read_text()
    assert old in text
    path = tmp_path / "arm.xml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("timestep", ["0", "-0.01"])
def test_a_timestep_of_at_most_zero_is_refused(tmp_path, timestep):
    path = _edited(tmp_path, 'timestep="0.005"', f'timestep="{timestep}"')
    with pytest.raises(ModelError, match=rf'<option timestep="{timestep}"> is not a positive number of seconds: '
                                         r'set e.g. <option timestep="0.005"/>'):
        load_arm(path, "torque")


def test_a_reversed_joint_range_is_refused(tmp_path):
    path = _edited(tmp_path, 'name="j2" type="hinge" axis="0 0 1" range="-2.5 2.5"',
                   'name="j2" type="hinge" axis="0 0 1" range="2.5 -2.5"')
    with pytest.raises(ModelError, match=r"joint 'j2' has range=\"2.5 -2.5\", lower above upper, which MuJoCo would "
                                         r"make an unlimited joint: give the lower limit first"):
        load_arm(path, "kinematic")


def test_a_range_in_degrees_that_was_meant_as_radians_is_refused(tmp_path):
    path = _edited(tmp_path, '<compiler angle="radian" autolimits="true"/>', "")
    with pytest.raises(ModelError, match=r"joint 'j2' may turn only from -0.04363 to 0.04363 rad, under 0.1 rad: "
                                         r"MuJoCo reads range in degrees unless the file has "
                                         r"<compiler angle=\"radian\"/>"):
        load_arm(path, "kinematic")


def test_the_example_arm_has_its_ranges_in_radians():
    arm = load_arm(USER_ARM, "kinematic")
    np.testing.assert_array_equal(arm.joint_ranges[1:], [[-2.5, 2.5]] * 3)
    assert np.isinf(arm.joint_ranges[0]).all()


def test_model_errors_are_value_errors_for_the_clis():
    assert issubclass(ModelError, ValueError)


@pytest.mark.parametrize("model", [None, 3])
def test_a_model_that_is_neither_a_name_nor_a_path_is_named(model):
    with pytest.raises(ModelError, match=f"model must be a bundled arm's name or the path to an MJCF file, got {model}"):
        dm_environment.load(model=model)


def test_dm_env_refuses_a_seed_its_random_state_cannot_take():
    with pytest.raises(ValueError, match=r"seed must be below 2\*\*32 for dm_env's RandomState, got 1099511627776"):
        dm_environment.load(seed=2**40)


@pytest.mark.parametrize("kwargs, message", [
    (dict(width="x"), "frame width must be a positive integer number of pixels, got 'x'"),
    (dict(height=0), "frame height must be a positive integer number of pixels, got 0"),
    (dict(camera="side"), "no camera named 'side' in the model; it has: top, perspective"),
])
def test_frame_settings_are_checked_when_the_env_is_made(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("arm_mj/TwoLinkTorque-v0", render_mode="rgb_array", **kwargs)


def test_actions_that_are_not_numbers_are_named(single, vector):
    single.reset(seed=0)
    with pytest.raises(ValueError, match=r"action 'a' is not 2 numbers: pass one value per joint, in \[-1, 1\]"):
        single.step("a")
    vector.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions 'ab' are not numbers: pass a \(2, 2\) array, one row per arm"):
        vector.step("ab")
