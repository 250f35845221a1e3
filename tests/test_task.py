"""The tutorial's task semantics: observation layout, reward, hold rule, goal modes, bad input."""


import numpy as np
import pytest

from arm_mj.env import dm_environment as environment
from arm_mj.env.kinematic import forward_kinematics
from arm_mj.env.physics import DivergenceWarning
from arm_mj.env.task import reachable_annulus


def _env(model="two_link", mode="kinematic", **kwargs):
    env = environment.load(model, mode, seed=0, **kwargs)
    env.reset()
    return env


def _goal_on_finger(env):
    env.physics.set_target(env.physics.finger())


def test_observation_layout_is_the_tutorials(arm_mode):
    model, mode = arm_mode
    env = _env(model, mode)
    physics, task = env.physics, env.task
    step = env.step(np.zeros(task.n))
    obs = step.observation
    points = forward_kinematics(physics.joint_angles(), physics.arm.link_lengths)
    goal = physics.target()
    R = physics.arm.reach
    np.testing.assert_allclose(obs["points"], points.ravel() / R, atol=1e-9)
    np.testing.assert_allclose(obs["to_goal"], (goal - points).ravel() / (2 * R), atol=1e-9)
    assert obs["on_goal"].tolist() == [0.0]
    flat = task.flat_observation(physics)
    assert flat.shape == (4 * task.n + 1 + (task.n if mode != "kinematic" else 0),)
    np.testing.assert_array_equal(flat, np.concatenate(list(obs.values())))
    if mode != "kinematic":
        np.testing.assert_allclose(obs["velocity"], physics.joint_velocities())


def test_velocities_are_selectable():
    assert _env(mode="torque", velocities=False).task.obs_size == 9
    assert _env(mode="kinematic", velocities=True).task.obs_size == 11


def test_reward_is_the_tutorial_formula_and_the_sum_of_its_terms(arm_mode):
    model, mode = arm_mode
    env = _env(model, mode)
    rng = np.random.default_rng(0)
    for i in range(50):
        if i == 20:
            _goal_on_finger(env)
        step = env.step(rng.uniform(-1, 1, env.task.n) * (i < 20))
        terms = env.task.reward_terms(env.physics)
        assert step.reward == sum(terms.values())
        expected = -env.task.distance(env.physics) / (2 * env.physics.arm.reach) + (1.0 if env.task.on_goal(env.physics) else 0.0)
        assert step.reward == pytest.approx(expected, abs=1e-15)
        distance = np.linalg.norm(env.physics.target() - env.physics.finger())
        assert env.task.distance(env.physics) == pytest.approx(distance, abs=1e-12)


def test_reward_on_the_goal_point_is_exactly_one():
    env = _env()
    _goal_on_finger(env)
    assert env.step(np.zeros(2)).reward == 1.0


def test_on_goal_means_strictly_inside_the_square():
    env = _env()
    finger = env.physics.finger()
    for offset, inside in [((0.0199, 0.0), True), ((0.02, 0.0), False), ((0.0, -0.0201), False), ((0.015, 0.019), True)]:
        env.physics.set_target(finger + np.array(offset))
        env.step(np.zeros(2))
        assert env.task.on_goal(env.physics) is inside, offset


def test_hold_rule_terminates_on_the_51st_consecutive_on_goal_step():
    env = _env()
    _goal_on_finger(env)
    for i in range(1, 52):
        step = env.step(np.zeros(2))
        assert env.task.hold == i
        assert step.last() == (i == 51), i
    assert step.discount == 0.0 and env.task.succeeded


def test_leaving_the_goal_restarts_the_counter():
    env = _env()
    _goal_on_finger(env)
    goal = env.physics.target().copy()
    for _ in range(29):
        env.step(np.zeros(2))
    assert env.task.hold == 29
    env.physics.set_target(goal + 0.05)  # the finger leaves at step 30 ...
    env.step(np.zeros(2))
    assert env.task.hold == 0 and not env.task.on_goal(env.physics)
    env.physics.set_target(goal)  # ... and the count starts again from 1
    for i in range(1, 52):
        step = env.step(np.zeros(2))
        assert env.task.hold == i
        assert step.last() == (i == 51)


def test_leaving_in_x_only_also_restarts_the_counter():
    # The tutorial's nested if skipped this reset when y stayed inside.
    env = _env()
    _goal_on_finger(env)
    goal = env.physics.target().copy()
    for _ in range(10):
        env.step(np.zeros(2))
    env.physics.set_target(goal + np.array([0.03, 0.0]))
    env.step(np.zeros(2))
    assert env.task.hold == 0


def test_hold_steps_is_configurable():
    env = _env(hold_steps=5)
    _goal_on_finger(env)
    steps = [env.step(np.zeros(2)) for _ in range(6)]
    assert [s.last() for s in steps] == [False] * 5 + [True]


def test_time_limit_is_a_truncation_of_exactly_200_or_300_steps(arm_mode):
    model, mode = arm_mode
    env = environment.load(model, mode, seed=1, hold_steps=1000)
    env.reset()
    count = 0
    while True:
        step = env.step(np.zeros(env.task.n))
        count += 1
        if step.last():
            break
    assert count == {"two_link": 200, "three_link": 300}[model]
    assert step.discount == 1.0


def test_random_goals_are_area_uniform_over_the_reachable_annulus():
    env = _env(goal_mode="random")
    r_min, r_max = reachable_annulus(env.physics.arm)
    assert r_min == pytest.approx(0.1 * np.sqrt(2 + 2 * np.cos(2.79)), abs=2e-3)
    radii = np.array([np.linalg.norm(env.task.sample_goal()) for _ in range(4000)])
    assert radii.min() >= r_min and radii.max() <= r_max
    # Area-uniform: the share inside radius r is (r^2 - r_min^2) / (R^2 - r_min^2).
    mid = np.sqrt((r_min**2 + r_max**2) / 2)
    assert np.mean(radii < mid) == pytest.approx(0.5, abs=0.03)


def test_square_goals_cover_the_seeds_square_unreachable_corners_included():
    env = _env(goal_mode="square")
    goals = np.array([env.task.sample_goal() for _ in range(4000)])
    assert np.all(np.abs(goals) <= 0.2)
    unreachable = np.linalg.norm(goals, axis=1) > 0.2
    assert np.mean(unreachable) == pytest.approx(1 - np.pi / 4, abs=0.03)


def test_fixed_goal_and_its_bounds():
    env = _env(goal_mode="fixed", goal=(0.05, -0.12))
    np.testing.assert_allclose(env.physics.target(), [0.05, -0.12])
    with pytest.raises(ValueError, match="outside the square"):
        _env(goal_mode="fixed", goal=(0.5, 0.0))


def test_moving_goal_travels_at_its_speed_and_never_terminates():
    env = _env(mode="torque", goal_mode="moving", goal_speed=0.05, hold_steps=0)
    positions = []
    for _ in range(199):
        step = env.step(np.zeros(2))
        assert not step.last()
        positions.append(env.physics.target().copy())
        assert env.task.info(env.physics)["tracking_error"] == env.task.distance(env.physics)
    speeds = np.linalg.norm(np.diff(positions, axis=0), axis=1) / 0.1
    np.testing.assert_allclose(speeds, 0.05, rtol=1e-3)  # chords of a circle: just under the arc speed


def test_tolerance_reward_is_one_on_the_goal_and_falls_off():
    env = _env(reward="tolerance")
    _goal_on_finger(env)
    assert env.step(np.zeros(2)).reward == 1.0
    env.physics.set_target(env.physics.finger() + np.array([0.1, 0.0]))
    reward = env.step(np.zeros(2)).reward
    assert 0.0 < reward < 1.0
    assert reward == sum(env.task.reward_terms(env.physics).values())


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_are_refused(bad):
    env = _env()
    with pytest.raises(ValueError, match="NaN or infinity"):
        env.step(np.array([0.0, bad]))


def test_wrong_action_shape_is_refused():
    with pytest.raises(ValueError, match=r"expected \(2,\)"):
        _env().step(np.zeros(3))


def test_out_of_range_actions_are_clipped():
    a, b = _env(), _env()
    a.step(np.array([5.0, -7.0]))
    b.step(np.array([1.0, -1.0]))
    np.testing.assert_array_equal(a.physics.joint_angles(), b.physics.joint_angles())


def test_divergence_ends_the_episode_with_a_warning_and_finite_observations():
    env = _env(mode="torque")
    env.physics.data.qvel[:] = 1e30
    with pytest.warns(DivergenceWarning, match="diverged"):
        step = env.step(np.zeros(2))
    assert step.last() and step.discount == 1.0
    assert all(np.isfinite(v).all() for v in step.observation.values())
    assert env.reset().first() and not env.physics.diverged


def test_position_servo_and_torque_arm_stop_within_a_control_step():
    # The dynamics numbers are chosen for this (assets/README.md).
    for mode, push in [("position", 1.0), ("torque", 1.0)]:
        env = _env(mode=mode, hold_steps=1000)
        env.physics.set_joint_angles([0.0, 0.5])
        for _ in range(5):
            env.step(np.full(2, push))
        env.step(np.zeros(2))
        if mode == "torque":
            assert np.abs(env.physics.joint_velocities()).max() < 0.01, mode
        before = env.physics.joint_angles().copy()
        env.step(np.zeros(2))
        moved = np.abs(env.physics.joint_angles() - before).max()
        assert moved < 1e-4, (mode, moved)


def test_the_task_maths_gives_one_arm_and_n_arms_the_same_numbers():
    from arm_mj.env import reach_math

    rng = np.random.default_rng(0)
    n, N, half, reach = 3, 64, 0.02, 0.3
    sensed = rng.uniform(-0.3, 0.3, (N, 3 * (n + 1)))
    velocity = rng.uniform(-30, 30, (N, n))
    layout, offset = reach_math.observation_layout(n, reach, np.array([0.05, -0.02]))
    f, g = reach_math.sensed_columns(n)
    dx, dy = sensed[:, g] - sensed[:, f], sensed[:, g + 1] - sensed[:, f + 1]
    dx[:8], dy[:8] = rng.uniform(-0.03, 0.03, (2, 8))  # some on the goal
    on_goal = reach_math.inside_goal(dx, dy, half)
    assert 0 < on_goal.sum() < N
    distance = reach_math.distance(dx, dy)
    obs = reach_math.observation(layout, offset, sensed, on_goal, velocity, np.empty((N, 4 * n + 1 + n)))
    hold = rng.integers(0, 60, N)
    for reward in reach_math.REWARD_TYPES:
        terms = reach_math.reward_terms(distance, on_goal, reward, half, reach)
        total = reach_math.total_reward(terms)
        for i in range(N):
            x, y = dx[i].item(), dy[i].item()
            one_goal = reach_math.inside_goal(x, y, half)
            assert one_goal is bool(on_goal[i]) and reach_math.distance(x, y) == distance[i]
            one = reach_math.reward_terms(reach_math.distance(x, y), one_goal, reward, half, reach)
            assert list(one) == list(terms) and [one[k] for k in one] == [terms[k][i] for k in terms]
            assert reach_math.total_reward(one) == total[i]
            single = reach_math.observation(layout, offset, sensed[i], one_goal, velocity[i], np.empty(4 * n + 1 + n))
            np.testing.assert_array_equal(single, obs[i])
            assert reach_math.next_hold(int(hold[i]), one_goal) == reach_math.next_hold(hold, on_goal)[i]
            assert reach_math.held(int(hold[i]), 50, False) == reach_math.held(hold, 50, False)[i]
    assert not reach_math.held(hold, 0, True).any()
    assert (np.abs(obs[:, 4 * n + 1 :]) <= reach_math.MAX_JOINT_SPEED).all() and obs[:, 4 * n].sum() == on_goal.sum()
    circles = np.stack([reach_math.draw_circle(np.random.default_rng(i), 0.01, reach, half, 0.05) for i in range(4)])
    t = np.array([0.0, 0.1, 2.5, 10.0])
    np.testing.assert_array_equal(reach_math.circle_point(circles, t),
                                  [reach_math.circle_point(c, s) for c, s in zip(circles, t.tolist())])
    np.testing.assert_allclose(np.linalg.norm(reach_math.circle_point(circles, t), axis=1), circles[:, 0])
