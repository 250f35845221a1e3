"""One control step of an arm, shared by the dm_env and the Gymnasium interfaces.

How an episode ends is said in explicit fields, not decoded from a discount.
"""

from __future__ import annotations

import dataclasses

from arm_mj.env.physics import ArmPhysics
from arm_mj.env.task import ReachTask


@dataclasses.dataclass(frozen=True)
class StepOutcome:
    reward: float
    success: bool
    """the hold rule is met: the episode terminates, with no value beyond this state"""
    diverged: bool
    """the simulation went unstable and MuJoCo reset it: the episode ends by truncation,
    since nothing the agent did made this a terminal state"""

    @property
    def terminated(self) -> bool:
        return self.success and not self.diverged

    @property
    def truncated(self) -> bool:
        """Ended early by divergence; the time limit is each interface's own."""
        return self.diverged


def advance(physics: ArmPhysics, task: ReachTask, action, n_sub_steps: int) -> StepOutcome:
    """Apply `action`, step the physics one control step, and say how the episode stands."""
    task.before_step(action, physics)
    physics.step(n_sub_steps)
    task.after_step(physics)
    return StepOutcome(task.get_reward(physics), task.succeeded, physics.diverged)
