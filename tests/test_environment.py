"""dm_env environment: dm_env's own conformance tests, specs, seeding, warnings."""

import itertools
import unittest

import numpy as np
import pytest
from dm_env import test_utils

from arm_mj.env import dm_environment as environment

ARM_MODES = list(itertools.product(("two_link", "three_link"), ("kinematic", "position", "torque")))


def _conformance_case(model, mode):
    class Case(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self):
            return environment.load(model, mode, seed=0, hold_steps=3)

        def make_action_sequence(self):
            rng = np.random.default_rng(0)
            for _ in range(450):  # past the time limit, so the episode end is exercised
                yield rng.uniform(-1, 1, size=3 if model == "three_link" else 2)

    Case.__name__ = Case.__qualname__ = f"TestDmEnvConformance_{model}_{mode}"
    return Case


for _model, _mode in ARM_MODES:
    _case = _conformance_case(_model, _mode)
    globals()[_case.__name__] = _case
del _case


def _rollout(env, actions):
    trajectory = [env.reset()]
    for action in actions:
        trajectory.append(env.step(action))
    return trajectory


def test_specs_match_observations(arm_mode):
    env = environment.load(*arm_mode, seed=0)
    step = env.reset()
    spec = env.observation_spec()
    assert list(spec) == list(step.observation)
    for name, array in step.observation.items():
        spec[name].validate(array)
        assert np.isfinite(array).all()
    action_spec = env.action_spec()
    assert action_spec.shape == (env.task.n,)
    np.testing.assert_array_equal(action_spec.minimum, -1.0)
    np.testing.assert_array_equal(action_spec.maximum, 1.0)


def test_flat_observation_matches_the_gym_layout(arm_mode):
    env = environment.load(*arm_mode, seed=0, flat_observation=True)
    obs = env.reset().observation["observations"]
    assert obs.shape == (env.task.obs_size,)


def test_same_seed_same_trajectory_step_by_step(arm_mode):
    rng = np.random.default_rng(0)
    n = 3 if arm_mode[0] == "three_link" else 2
    actions = rng.uniform(-1, 1, size=(120, n))
    a = _rollout(environment.load(*arm_mode, seed=7), actions)
    b = _rollout(environment.load(*arm_mode, seed=7), actions)
    for x, y in zip(a, b):
        assert x.step_type == y.step_type and x.reward == y.reward
        for key in x.observation:
            np.testing.assert_array_equal(x.observation[key], y.observation[key])


def test_initial_states_differ_across_seeds_and_episodes(arm_mode):
    starts = []
    for seed in range(3):
        env = environment.load(*arm_mode, seed=seed)
        for _ in range(2):
            env.reset()
            starts.append(np.concatenate([env.physics.joint_angles(), env.physics.target()]))
    starts = np.array(starts)
    assert len(np.unique(starts.round(9), axis=0)) == len(starts)


def test_no_mujoco_warning_in_a_simulated_minute_of_random_actions(arm_mode):
    env = environment.load(*arm_mode, seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    simulated = 0.0
    for _ in range(round(60 / env.control_timestep())):
        step = env.step(rng.uniform(-1, 1, size=env.task.n))
        assert not env.physics.diverged
        if step.last():
            # A reset clears MuJoCo's warning counters: read them first.
            assert env.physics.data.warning.number.sum() == 0, env.physics.data.warning.number
            simulated += env.physics.data.time
            env.reset()
    simulated += env.physics.data.time
    assert env.physics.data.warning.number.sum() == 0, env.physics.data.warning.number
    assert simulated == pytest.approx(60.0)
