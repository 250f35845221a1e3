"""The dm_env environment over our physics and task, with the time limit counted
in control steps, and the one construction both interfaces use.

No batched form: dm_env's contract is one episode's TimeStep stream. N arms in
one call are the Gymnasium vector env (arm_mj.env.vector), on the same task."""

from __future__ import annotations

import collections
import numbers

import dm_env
import numpy as np
from dm_control.rl import control
from dm_env import specs

from arm_mj.env.models import load_arm
from arm_mj.env.physics import ArmPhysics
from arm_mj.env.registration import default_time_limit
from arm_mj.env.step import advance
from arm_mj.env.task import CONTROL_DT, ReachOptions, ReachTask

__all__ = ["CONTROL_DT", "ReachEnvironment", "build", "load"]


class ReachEnvironment(dm_env.Environment):
    """dm_control's `control.Environment` contract (reset, step, specs, `physics`, `task`),
    stepped by the same `advance` as the Gymnasium env.

    The time limit is an exact count of control steps: `control.Environment`
    derives it as time_limit / control_timestep in floating point, which gives
    one step too many for 20 s at 0.1 s. Success gives discount 0; divergence
    and the time limit end the episode with discount 1 (a truncation).
    """

    def __init__(self, physics: ArmPhysics, task: ReachTask, time_limit_steps: int, flat_observation: bool = False):
        if (isinstance(time_limit_steps, bool) or not isinstance(time_limit_steps, numbers.Integral)
                or time_limit_steps < 1):
            raise ValueError(f"time_limit_steps must be a whole number of steps >= 1, got {time_limit_steps!r}: "
                             f"pass e.g. {100 * task.n}, or None for 100 per joint")
        if not isinstance(flat_observation, bool):
            raise ValueError(f"flat_observation must be True or False, got {flat_observation!r}: pass a bool")
        self.physics, self.task = physics, task
        self.time_limit_steps = int(time_limit_steps)
        self.n_sub_steps = control.compute_n_steps(physics.control_dt, physics.timestep())
        self.flat_observation = flat_observation
        self.step_count = 0
        self._reset_next_step = True

    def _observation(self):
        observation = self.task.get_observation(self.physics)
        return control.flatten_observation(observation) if self.flat_observation else observation

    def reset(self) -> dm_env.TimeStep:
        self._reset_next_step = False
        self.step_count = 0
        with self.physics.reset_context():
            self.task.initialize_episode(self.physics)
        return dm_env.restart(self._observation())

    def step(self, action) -> dm_env.TimeStep:
        if self._reset_next_step:
            return self.reset()
        outcome = advance(self.physics, self.task, action, self.n_sub_steps)
        self.step_count += 1
        observation = self._observation()
        if outcome.terminated:
            self._reset_next_step = True
            return dm_env.termination(outcome.reward, observation)
        if outcome.truncated or self.step_count >= self.time_limit_steps:
            self._reset_next_step = True
            return dm_env.truncation(outcome.reward, observation)
        return dm_env.transition(outcome.reward, observation)

    def action_spec(self):
        return self.task.action_spec(self.physics)

    def observation_spec(self):
        spec = self.task.observation_spec(self.physics)
        if not self.flat_observation:
            return spec
        size = sum(int(np.prod(s.shape)) for s in spec.values())
        key = control.FLAT_OBSERVATION_KEY
        return collections.OrderedDict({key: specs.Array((size,), np.float64, key)})

    def control_timestep(self) -> float:
        """Seconds between agent actions."""
        return self.physics.timestep() * self.n_sub_steps


def build(model: str = "two_link", mode: str = "torque", options: ReachOptions | None = None,
          seed=None) -> tuple[ArmPhysics, ReachTask]:
    """Physics and task for `model` in `mode` with `options`: the one construction every environment uses."""
    options = ReachOptions() if options is None else options
    arm = load_arm(model, mode)
    physics = ArmPhysics.from_arm(arm, control_dt=options.control_dt, physics_dt=options.physics_dt)
    return physics, ReachTask(arm, options, random=seed)


def load(
    model: str = "two_link",
    mode: str = "torque",
    *,
    time_limit_steps: int | None = None,
    flat_observation: bool = False,
    seed=None,
    **options,
) -> ReachEnvironment:
    """A dm_env environment, as `dm_control.suite.load` gives one.

    `model` is a bundled name or an MJCF path, `mode` kinematic / position /
    torque; `options` are `ReachOptions`' (goal_mode, goal, goal_speed, hold_steps,
    reward, velocities, goal_size, curled_starts, control_dt, physics_dt). `seed`
    seeds the task's RandomState. The time limit is 100 steps per joint unless
    `time_limit_steps` is given.
    """
    physics, task = build(model, mode, ReachOptions.of(**options), seed=seed)
    steps = default_time_limit(task.n) if time_limit_steps is None else time_limit_steps
    return ReachEnvironment(physics, task, steps, flat_observation=flat_observation)
