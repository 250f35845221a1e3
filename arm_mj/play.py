"""The seeds' mouse demo in MuJoCo's viewer: drag the goal, the trained arm follows.

    python -m arm_mj.play --checkpoint runs/two_link-kinematic-random-s0

In the viewer, double-click the goal square to select it, then Ctrl + right
drag to move it (MuJoCo moves mocap bodies that way). Keys: R reset, P pause,
G switch goal mode (drag -> moving -> random). Needs a display; on a headless
machine use `python -m arm_mj.video`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import mujoco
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
        # The goal may have moved since the last step (mouse or script): observe it first.
        mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
        task.refresh(physics)
        _, _, _, _, info = env.step(self.policy(task.flat_observation(physics)))
        return info


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m arm_mj.play", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, help="checkpoint.pt or its run directory")
    args = parser.parse_args(argv)
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print("error: no display (DISPLAY is unset), so the interactive viewer cannot open. "
              f"Render a video instead: python -m arm_mj.video --checkpoint {args.checkpoint}", file=sys.stderr)
        return 2

    import mujoco.viewer

    from arm_mj.evaluate import load_policy

    policy, env, _ = load_policy(args.checkpoint)
    loop = PlayLoop(env, policy)
    loop.reset(seed=0)
    physics = loop.env.physics

    def on_key(keycode: int) -> None:
        key = chr(keycode) if 0 < keycode < 256 else ""
        if key == "R":
            loop.reset()
        elif key == "P":
            loop.paused = not loop.paused
        elif key == "G":
            print(f"goal mode: {loop.switch_goal_mode()}")

    print(__doc__.split("\n\n")[2])
    with mujoco.viewer.launch_passive(physics.model.ptr, physics.data.ptr, key_callback=on_key) as viewer:
        while viewer.is_running():
            started = time.perf_counter()
            with viewer.lock():
                loop.tick()
            viewer.sync()
            time.sleep(max(0.0, physics.control_dt - (time.perf_counter() - started)))
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
