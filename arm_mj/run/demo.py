"""The interactive demo's policy loop, without a window: the tutorial's mouse demo,
where the goal moves and the trained arm follows. `python -m arm_mj.play` shows it."""

from __future__ import annotations

import numpy as np

GOAL_MODES = ("drag", "moving", "random")


class PlayLoop:
    """The demo's policy loop, with no window: each tick observes the goal where
    it is now (the user may have dragged it), acts and steps the arm.

    The hold rule and the time limit never end the demo: the arm keeps reaching.
    """

    def __init__(self, env, policy, goal_speed: float = 0.05, seed: int = 0):
        self.env = env.unwrapped
        self.policy = policy
        self.goal_mode = "drag"
        self.goal_speed = goal_speed
        self.paused = False
        self.rng = np.random.default_rng(seed)
        self.t = 0.0
        self._circle = (0.6 * self.env.task.reach, 0.0)

    def reset(self, seed: int | None = None) -> None:
        self.env.reset(seed=seed)
        self.t = 0.0

    def set_target(self, xy) -> None:
        self.env.physics.set_target(xy)

    def switch_goal_mode(self) -> str:
        self.goal_mode = GOAL_MODES[(GOAL_MODES.index(self.goal_mode) + 1) % len(GOAL_MODES)]
        if self.goal_mode == "random":
            self.set_target(self.env.task.sample_goal())
        return self.goal_mode

    def tick(self) -> dict:
        """One control step; returns the step's info (distance, on_goal, hold, ...)."""
        env, task, physics = self.env, self.env.task, self.env.physics
        if self.paused:
            return task.info(physics)
        self.t += physics.control_dt
        if self.goal_mode == "moving":
            radius, phase = self._circle
            angle = phase + self.goal_speed / radius * self.t
            self.set_target(radius * np.array([np.cos(angle), np.sin(angle)]))
        elif self.goal_mode == "random" and task.succeeded:
            self.set_target(task.sample_goal())
        # The goal may have moved since the last step (mouse or script): bring the sensors up to date first.
        physics.forward()
        _, _, _, _, info = env.step(self.policy(task.flat_observation(physics)))
        return info
