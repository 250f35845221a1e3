"""The dm_env environment: dm_control's `control.Environment` over our physics
and task, with the time limit counted in control steps."""

from __future__ import annotations

from dm_control.rl import control

from arm_mj.models import load_arm
from arm_mj.physics import ArmPhysics
from arm_mj.registration import default_time_limit
from arm_mj.task import ReachTask

CONTROL_DT = 0.1
"""the seeds' dt: one action every 0.1 s in every mode, so the modes compare like for like"""


class ReachEnvironment(control.Environment):
    """`control.Environment` whose step limit is an exact count of control steps.

    dm_control derives the limit as time_limit / (timestep * n_sub_steps) in
    floating point, which gives 200.00000000000003 for 20 s at 0.1 s and so one
    step too many; the seeds count steps.
    """

    def __init__(self, physics: ArmPhysics, task: ReachTask, time_limit_steps: int, **kwargs):
        super().__init__(
            physics, task, time_limit=time_limit_steps * physics.control_dt, control_timestep=physics.control_dt, **kwargs
        )
        self._step_limit = int(time_limit_steps)
        self.time_limit_steps = int(time_limit_steps)


def build(
    model: str = "two_link",
    mode: str = "torque",
    *,
    control_dt: float = CONTROL_DT,
    physics_dt: float | None = None,
    seed=None,
    **task_kwargs,
) -> tuple[ArmPhysics, ReachTask]:
    """Physics and task for `model` in `mode`: the one construction both environments use."""
    arm = load_arm(model, mode)
    physics = ArmPhysics.from_arm(arm, control_dt=control_dt, physics_dt=physics_dt)
    task = ReachTask(arm, random=seed, **task_kwargs)
    return physics, task


def load(
    model: str = "two_link",
    mode: str = "torque",
    *,
    time_limit_steps: int | None = None,
    flat_observation: bool = False,
    seed=None,
    control_dt: float = CONTROL_DT,
    physics_dt: float | None = None,
    **task_kwargs,
) -> ReachEnvironment:
    """A dm_env environment, as `dm_control.suite.load` gives one.

    `model` is a bundled name or an MJCF path, `mode` kinematic / position /
    torque; `task_kwargs` go to `ReachTask` (goal_mode, goal, goal_speed,
    hold_steps, reward, velocities). `seed` seeds the task's RandomState.
    """
    physics, task = build(model, mode, control_dt=control_dt, physics_dt=physics_dt, seed=seed, **task_kwargs)
    steps = default_time_limit(task.n) if time_limit_steps is None else time_limit_steps
    return ReachEnvironment(physics, task, steps, flat_observation=flat_observation)
