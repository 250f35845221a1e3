"""The Gymnasium interface: a thin adapter over the same physics and task as
the dm_env environment (arm_mj.environment), and the registered ids."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from dm_control.rl import control
from gymnasium import spaces

from arm_mj.environment import CONTROL_DT, build
from arm_mj.registration import default_time_limit
from arm_mj.task import SEED_GOAL

class ArmReachEnv(gym.Env):
    """Reach a goal with a planar MuJoCo arm and hold the finger on it.

    Keyword arguments (all pass through `gym.make`): model (bundled name or MJCF
    path), mode (kinematic / position / torque), goal_mode (random / fixed /
    square / moving), goal (the fixed goal, m), goal_speed (moving goal, m/s),
    hold_steps (terminate after hold_steps + 1 on-goal steps), reward (seeds /
    tolerance), velocities (append joint velocities; default on in dynamic
    modes), control_dt, physics_dt, render_mode ('rgb_array'), width, height,
    camera.

    `reset(options={"goal": (x, y), "joint_angles": [...]})` starts an episode
    from a given goal and pose (used for the held-out evaluation set).
    Out-of-range actions are clipped to [-1, 1]; NaN or infinite actions raise
    ValueError. The time limit is the registered `max_episode_steps`
    (gymnasium's TimeLimit wrapper).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / CONTROL_DT)}

    def __init__(
        self,
        model: str = "two_link",
        mode: str = "torque",
        *,
        goal_mode: str = "random",
        goal=SEED_GOAL,
        goal_speed: float = 0.05,
        hold_steps: int = 50,
        reward: str = "seeds",
        velocities: bool | None = None,
        control_dt: float = CONTROL_DT,
        physics_dt: float | None = None,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        camera: str = "top",
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode '{render_mode}' is not supported: use 'rgb_array' or None")
        self.physics, self.task = build(
            model,
            mode,
            control_dt=control_dt,
            physics_dt=physics_dt,
            goal_mode=goal_mode,
            goal=goal,
            goal_speed=goal_speed,
            hold_steps=hold_steps,
            reward=reward,
            velocities=velocities,
        )
        self._n_sub_steps = control.compute_n_steps(control_dt, self.physics.timestep())
        low, high = self.task.observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.task.n,), dtype=np.float32)
        self.metadata = {**self.metadata, "render_fps": 1.0 / control_dt}
        self.render_mode = render_mode
        self.default_time_limit = default_time_limit(self.task.n)
        self._render_args = (width, height, camera)
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # The task draws every random number of the episode from the env's generator.
        self.task._random = self.np_random
        options = options or {}
        with self.physics.reset_context():
            self.task.initialize_episode(self.physics)
            if "joint_angles" in options:
                self.physics.set_joint_angles(options["joint_angles"])
            if "goal" in options:
                self.physics.set_target(options["goal"])
            if options:
                self.task.start_from_current(self.physics)
        return self.task.flat_observation(self.physics), self.task.info(self.physics)

    def step(self, action):
        task, physics = self.task, self.physics
        task.before_step(action, physics)
        physics.step(self._n_sub_steps)
        task.after_step(physics)
        ending = task.get_termination(physics)
        terminated = ending == 0.0
        truncated = ending == 1.0  # divergence: the episode ends without a terminal state
        return task.flat_observation(physics), task.get_reward(physics), terminated, truncated, task.info(physics)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; make the env with render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from arm_mj.render import FrameRenderer

            width, height, camera = self._render_args
            self._renderer = FrameRenderer(self.physics.model.ptr, width=width, height=height, camera=camera)
        return self._renderer.render(self.physics.data.ptr, on_goal=self.task.on_goal)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def make_env(model: str = "two_link", mode: str = "torque", max_episode_steps: int | None = None, **kwargs) -> gym.Env:
    """`gym.make` for any arm, bundled or a user's MJCF path, with the seeds' time
    limit for its number of links unless `max_episode_steps` is given."""
    import arm_mj  # noqa: F401  (registers the ids)
    from arm_mj.models import load_arm
    from arm_mj.registration import GENERIC_ID

    if max_episode_steps is None:
        max_episode_steps = default_time_limit(load_arm(model, "kinematic").n_joints)
    return gym.make(GENERIC_ID, model=model, mode=mode, max_episode_steps=max_episode_steps, **kwargs)
