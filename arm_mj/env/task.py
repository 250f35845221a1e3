"""The reach task, in dm_control's three verbs: initialise an episode, observe,
reward. The only copy of the tutorial's observation, reward and hold rule; the
dm_env and Gymnasium environments both call it."""

from __future__ import annotations

import collections
import math
import numbers

import numpy as np
from dm_control.suite import base
from dm_control.utils import rewards
from dm_env import specs

from arm_mj.env.kinematic import forward_kinematics
from arm_mj.env.models import ArmModel
from arm_mj.env.physics import ArmPhysics

GOAL_MODES = ("random", "fixed", "square", "moving")
REWARD_TYPES = ("tutorial", "tolerance")
MAX_JOINT_SPEED = 20.0
"""rad/s: observed joint velocities saturate here, as a real encoder's rate estimate does,
so the observation has finite bounds (the arms move at a few rad/s)"""
TUTORIAL_GOAL = (-0.1, -0.1)
"""the tutorial's goal, (100, 100) px with the base at (200, 200) px, in metres"""


def reachable_annulus(arm: ArmModel, samples: int = 20000) -> tuple[float, float]:
    """(r_min, r_max): the finger's reachable distances from the base.

    Joint limits leave a hole around the base (a 2-link arm whose elbow stops
    short of folding cannot touch its own shoulder). Measured on a fixed sample
    of poses, so the same arm always gives the same annulus.
    """
    ranges = np.where(np.isinf(arm.joint_ranges), np.sign(arm.joint_ranges) * np.pi, arm.joint_ranges)
    angles = np.random.RandomState(0).uniform(ranges[:, 0], ranges[:, 1], size=(samples, arm.n_joints))
    radii = np.linalg.norm(forward_kinematics(angles, arm.link_lengths)[:, -1], axis=-1)
    return float(radii.min()), arm.reach


def check_curled_starts(share) -> None:
    """A ValueError naming `curled_starts` unless `share` is a number in [0, 1]."""
    if isinstance(share, bool) or not isinstance(share, numbers.Real) or not 0.0 <= share <= 1.0:
        raise ValueError(f"curled_starts must be a share of episodes in [0, 1], got {share!r}: "
                         f"pass e.g. 0.25, or 0 for uniform starts")


class ReachTask(base.Task):
    """Move the finger into the goal square and hold it there.

    Observation (4n + 1 values, the tutorial's layout): the n joint points after the
    base / R, the n vectors goal - point / 2R, the on-goal flag; joint
    velocities (rad/s) are appended when `velocities` is true (the default for
    the dynamic modes).
    Reward ('tutorial'): -|goal - finger| / 2R, plus 1 on each step the finger is
    strictly inside the goal square. ('tolerance'): dm_control's
    `rewards.tolerance` of the distance, 1 inside the square's half side,
    falling off as a Gaussian over a margin of R.
    Start: each joint's angle uniform over its range (a free joint's over ±π);
    `curled_starts` is the share of episodes whose start is curled instead, every
    limited joint bent the same way (the arm wound up, its finger near the base), a
    training distribution of starts: held-out evaluation keeps the uniform ones.
    Termination: after `hold_steps` + 1 consecutive on-goal steps (the tutorial's
    `on_goal > 50`); the counter restarts the step the finger leaves.
    The goal mode 'moving' never terminates: the goal circles the base at
    `goal_speed` m/s and `info()['tracking_error']` reports the distance.
    """

    def __init__(
        self,
        arm: ArmModel,
        goal_mode: str = "random",
        goal=TUTORIAL_GOAL,
        goal_speed: float = 0.05,
        hold_steps: int = 50,
        reward: str = "tutorial",
        velocities: bool | None = None,
        goal_size: float = 0.04,
        curled_starts: float = 0.0,
        random=None,
    ):
        if goal_mode not in GOAL_MODES:
            raise ValueError(f"unknown goal_mode '{goal_mode}': choose one of {', '.join(GOAL_MODES)}")
        if reward not in REWARD_TYPES:
            raise ValueError(f"unknown reward '{reward}': choose one of {', '.join(REWARD_TYPES)}")
        if not isinstance(hold_steps, numbers.Integral) or isinstance(hold_steps, bool):
            raise ValueError(f"hold_steps must be a whole number of steps, got {hold_steps!r}: pass an int >= 0")
        if hold_steps < 0:
            raise ValueError(f"hold_steps must be >= 0, got {hold_steps}")
        try:
            fixed_goal = np.asarray(goal, dtype=float)
        except (TypeError, ValueError):
            fixed_goal = None
        if fixed_goal is None or fixed_goal.shape != (2,):
            raise ValueError(f"goal must be two numbers (x, y) in metres, got {goal!r}: pass e.g. goal=(-0.1, -0.1)")
        if not np.isfinite(fixed_goal).all():
            raise ValueError(f"goal {tuple(fixed_goal.tolist())} contains NaN or infinity: pass two finite numbers "
                             f"(x, y) in metres")
        try:
            goal_speed = float(goal_speed)
        except (TypeError, ValueError):
            raise ValueError(f"goal_speed must be a number (m/s), got {goal_speed!r}") from None
        if not math.isfinite(goal_speed) or goal_speed < 0 or (goal_mode == "moving" and goal_speed == 0):
            need = "> 0 for goal_mode 'moving'" if goal_mode == "moving" else ">= 0"
            raise ValueError(f"goal_speed must be a finite number {need} (m/s), got {goal_speed}")
        check_curled_starts(curled_starts)
        super().__init__(random=random)
        self._generator = np.random.RandomState(random) if not isinstance(
            random, (np.random.RandomState, np.random.Generator)) else random
        self.arm = arm
        self.goal_mode = goal_mode
        self.fixed_goal = fixed_goal
        self.goal_speed = goal_speed
        self.hold_steps = int(hold_steps)
        self.reward_type = reward
        self.velocities = arm.mode != "kinematic" if velocities is None else bool(velocities)
        self.half_size = goal_size / 2
        self.n = arm.n_joints
        self.reach = arm.reach
        self.r_min, self.r_max = reachable_annulus(arm)
        if goal_mode == "fixed":
            x, y = self.fixed_goal.tolist()
            radius = math.hypot(x, y)
            if radius < self.r_min or radius > self.r_max:
                beyond = ("; it lies outside the square of side 2R around the base" if max(abs(x), abs(y)) > arm.reach
                          else "")
                raise ValueError(
                    f"fixed goal {(x, y)} is {radius:.3f} m from the base, outside the reachable annulus "
                    f"{self.r_min:.3f} m <= r <= {self.r_max:.3f} m of this arm{beyond}: place it inside"
                )
        self._ranges = np.where(np.isinf(arm.joint_ranges), np.sign(arm.joint_ranges) * np.pi, arm.joint_ranges)
        self._limited = np.flatnonzero(np.isfinite(arm.joint_ranges[:, 1]))
        self.curled_starts = float(curled_starts)
        self.obs_size = 4 * self.n + 1 + (self.n if self.velocities else 0)
        self._layout, self._base_offset = self.observation_layout(np.zeros(2))
        self._action = np.empty(self.n)
        self._circle = (0.0, 0.0, 0.0, 1.0)  # moving goal: radius, phase, angular speed, direction
        self.restart_count()

    # --- episode --------------------------------------------------------------------------

    @property
    def random(self):
        """The generator every random draw of an episode comes from: a numpy
        `RandomState` (dm_control's) or `Generator` (Gymnasium's); the task only calls `uniform`."""
        return self._generator

    @random.setter
    def random(self, generator) -> None:
        self._generator = generator

    def initialize_episode(self, physics: ArmPhysics) -> None:
        physics.start_episode()
        self._layout, self._base_offset = self.observation_layout(physics.base)
        physics.set_joint_angles(self.sample_joint_angles())
        physics.set_target(self._sample_goal(physics))
        self.restart_count()

    def sample_joint_angles(self) -> np.ndarray:
        """A start pose drawn as this task draws one: uniform over each joint's range, or, in a
        `curled_starts` share of episodes, with every limited joint turned to one side (its
        drawn magnitude kept, clipped to the range), a side drawn per episode."""
        angles = self.random.uniform(self._ranges[:, 0], self._ranges[:, 1])
        # No draw beyond the pose unless curled starts are asked for: the uniform starts' stream stays as it was.
        if self.curled_starts > 0 and self.random.uniform() < self.curled_starts:
            side = 1.0 if self.random.uniform() < 0.5 else -1.0
            limited = self._limited
            angles[limited] = np.clip(side * np.abs(angles[limited]), self._ranges[limited, 0],
                                      self._ranges[limited, 1])
        return angles

    def restart_count(self) -> None:
        """Start the hold counter and the step count of a new episode."""
        self.hold = 0
        self.steps = 0

    def sample_goal(self) -> np.ndarray:
        """A goal drawn as this task's goal mode draws one (moving: the start of its path)."""
        if self.goal_mode == "fixed":
            return self.fixed_goal.copy()
        if self.goal_mode == "square":
            return self.random.uniform(-self.reach, self.reach, size=2)
        # Area-uniform over the reachable annulus: r^2 uniform between r_min^2 and R^2.
        radius = np.sqrt(self.random.uniform(self.r_min**2, self.r_max**2))
        angle = self.random.uniform(-np.pi, np.pi)
        return radius * np.array([np.cos(angle), np.sin(angle)])

    def _sample_goal(self, physics: ArmPhysics) -> np.ndarray:
        if self.goal_mode != "moving":
            return self.sample_goal()
        # A circle about the base, kept off the reach limits so the whole path is reachable.
        radius = self.random.uniform(max(self.r_min, 0.3 * self.reach) + self.half_size, 0.9 * self.reach)
        phase = self.random.uniform(-np.pi, np.pi)
        direction = 1.0 if self.random.uniform() < 0.5 else -1.0
        self._circle = (radius, phase, self.goal_speed / radius, direction)
        return self._moving_goal(physics.data.time)

    def _moving_goal(self, t: float) -> np.ndarray:
        radius, phase, omega, direction = self._circle
        angle = phase + direction * omega * t
        return radius * np.array([np.cos(angle), np.sin(angle)])

    # --- step -----------------------------------------------------------------------------

    def before_step(self, action, physics: ArmPhysics) -> None:
        action = np.asarray(action, dtype=float)
        if action.shape != (self.n,):
            raise ValueError(f"action has shape {action.shape}, expected ({self.n},): one value per joint")
        # One dot product screens for NaN / inf cheaply; the exact test runs only when it fails.
        if not math.isfinite(action @ action) and not np.isfinite(action).all():
            raise ValueError(
                f"action {action.tolist()} contains NaN or infinity: the agent produced an invalid "
                f"command; check its network outputs (actions must be finite, in [-1, 1])"
            )
        # Out-of-range actions are clipped to [-1, 1], as the tutorial does.
        clipped = self._action
        np.maximum(action, -1.0, out=clipped)
        np.minimum(clipped, 1.0, out=clipped)
        physics.set_action(clipped)

    def after_step(self, physics: ArmPhysics) -> None:
        if self.goal_mode == "moving":
            physics.set_target(self._moving_goal(physics.data.time))
        self.hold = self.hold + 1 if self.on_goal(physics) else 0
        self.steps += 1

    # --- measurements, from the physics given -----------------------------------------------

    def finger_to_goal(self, physics: ArmPhysics) -> tuple[float, float]:
        """(dx, dy): goal minus finger (m), from the sensors of the last step."""
        sensed = physics.sensed_positions
        finger, goal = 3 * (self.n - 1), 3 * self.n
        return sensed.item(goal) - sensed.item(finger), sensed.item(goal + 1) - sensed.item(finger + 1)

    def on_goal(self, physics: ArmPhysics) -> bool:
        """The finger is strictly inside the goal square."""
        dx, dy = self.finger_to_goal(physics)
        return abs(dx) < self.half_size and abs(dy) < self.half_size

    def distance(self, physics: ArmPhysics) -> float:
        """Finger-to-goal distance (m)."""
        return math.hypot(*self.finger_to_goal(physics))

    def _distance_and_on_goal(self, physics: ArmPhysics) -> tuple[float, bool]:
        # Both from one read of the sensors: reward and info need the pair on every step.
        dx, dy = self.finger_to_goal(physics)
        return math.hypot(dx, dy), abs(dx) < self.half_size and abs(dy) < self.half_size

    def observation_layout(self, base: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The (4n, 3(n+1)) matrix from sensed positions to the first 4n observation values."""
        n, R = self.n, self.reach
        layout = np.zeros((4 * n, 3 * (n + 1)))
        for k in range(n):
            for c in range(2):
                layout[2 * k + c, 3 * k + c] = 1.0 / R
                layout[2 * n + 2 * k + c, 3 * n + c] = 0.5 / R
                layout[2 * n + 2 * k + c, 3 * k + c] = -0.5 / R
        offset = None if not np.any(base) else -np.tile(base, n) / R
        return layout, offset

    # --- observation, reward, termination ---------------------------------------------------

    def flat_observation(self, physics: ArmPhysics) -> np.ndarray:
        """The observation as one vector, in the tutorial's layout (velocities last)."""
        n = self.n
        obs = np.empty(self.obs_size)
        # Points / R and (goal - point) / 2R in one product with the sensed positions.
        np.matmul(self._layout, physics.sensed_positions, out=obs[: 4 * n])
        if self._base_offset is not None:
            obs[: 2 * n] += self._base_offset
        obs[4 * n] = 1.0 if self.on_goal(physics) else 0.0
        if self.velocities:
            speed = obs[4 * n + 1 :]
            np.maximum(physics.sensed_velocities, -MAX_JOINT_SPEED, out=speed)
            np.minimum(speed, MAX_JOINT_SPEED, out=speed)
        return obs

    def get_observation(self, physics: ArmPhysics) -> collections.OrderedDict:
        obs = self.flat_observation(physics)
        n2 = 2 * self.n
        parts = collections.OrderedDict(
            points=obs[:n2], to_goal=obs[n2 : 2 * n2], on_goal=obs[2 * n2 : 2 * n2 + 1]
        )
        if self.velocities:
            parts["velocity"] = obs[2 * n2 + 1 :]
        return parts

    def observation_spec(self, physics: ArmPhysics) -> collections.OrderedDict:
        n2 = 2 * self.n
        parts = collections.OrderedDict(
            points=specs.Array((n2,), np.float64, "points"),
            to_goal=specs.Array((n2,), np.float64, "to_goal"),
            on_goal=specs.Array((1,), np.float64, "on_goal"),
        )
        if self.velocities:
            parts["velocity"] = specs.Array((self.n,), np.float64, "velocity")
        return parts

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the flat observation: points and vectors are normalised into [-1, 1]."""
        low = -np.ones(self.obs_size)
        low[4 * self.n] = 0.0
        high = np.ones(self.obs_size)
        low[4 * self.n + 1 :] = -MAX_JOINT_SPEED
        high[4 * self.n + 1 :] = MAX_JOINT_SPEED
        return low, high

    def action_spec(self, physics: ArmPhysics) -> specs.BoundedArray:
        return specs.BoundedArray((self.n,), np.float64, -1.0, 1.0, name="action")

    def reward_terms(self, physics: ArmPhysics) -> dict[str, float]:
        """The reward's terms for the current state; `get_reward` is exactly their sum."""
        return self._reward_terms(*self._distance_and_on_goal(physics))

    def _reward_terms(self, distance: float, on_goal: bool) -> dict[str, float]:
        if self.reward_type == "tolerance":
            value = rewards.tolerance(distance, bounds=(0.0, self.half_size), margin=self.reach)
            return {"reward_tolerance": float(value)}
        return {"reward_distance": -distance / (2 * self.reach), "reward_on_goal": 1.0 if on_goal else 0.0}

    def get_reward(self, physics: ArmPhysics) -> float:
        return float(sum(self.reward_terms(physics).values()))

    def relabel(self, obs: np.ndarray, next_obs: np.ndarray, achieved: np.ndarray):
        """(obs, next_obs, rewards) of transitions, (B, obs_size) flat observations each, as if their
        goal had been where the finger is in the observations `achieved`: hindsight replay's goals.
        Points and velocities stay; the point-to-goal vectors, the on-goal flags and the reward are
        those the task gives for that goal. The tutorial's reward only."""
        if self.reward_type == "tolerance":
            raise ValueError("hindsight goals need the tutorial's distance reward, not the tolerance reward")
        n = self.n
        # The observation's points are / R from the base, its vectors / 2R: a goal at the finger's
        # point g (/ R) gives the vectors (g - point) / 2 and the distance reward -|g - finger| / 2.
        goal = achieved[:, 2 * n - 2 : 2 * n]
        inside = self.half_size / self.reach
        out = []
        for o in (obs, next_obs):
            o = np.array(o, copy=True)
            points = o[:, : 2 * n].reshape(-1, n, 2)
            o[:, 2 * n : 4 * n] = ((goal[:, None, :] - points) / 2).reshape(-1, 2 * n)
            o[:, 4 * n] = (np.abs(goal - o[:, 2 * n - 2 : 2 * n]) < inside).all(axis=1)
            out.append(o)
        gap = goal - next_obs[:, 2 * n - 2 : 2 * n]
        rewards = -np.hypot(gap[:, 0], gap[:, 1]) / 2 + out[1][:, 4 * n]
        return out[0], out[1], rewards.astype(np.float32)

    @property
    def succeeded(self) -> bool:
        """The hold rule is met: more than `hold_steps` consecutive on-goal steps."""
        return self.goal_mode != "moving" and self.hold > self.hold_steps

    def get_termination(self, physics: ArmPhysics):
        if physics.diverged:
            return 1.0  # the episode ends, but not because of anything the agent did
        if self.succeeded:
            return 0.0
        return None

    def info(self, physics: ArmPhysics) -> dict:
        distance, on_goal = self._distance_and_on_goal(physics)
        info = {
            "distance": distance,
            "on_goal": on_goal,
            "hold": self.hold,
            "is_success": self.succeeded,
            "diverged": physics.diverged,
            **self._reward_terms(distance, on_goal),
        }
        if self.goal_mode == "moving":
            info["tracking_error"] = distance
        return info
