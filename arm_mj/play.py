"""The tutorial's mouse demo in MuJoCo's viewer: drag the goal, the trained arm follows.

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


def main(argv=None) -> int:
    from arm_mj.run.cli_support import OneLineParser, non_empty, one_line

    parser = OneLineParser(prog="python -m arm_mj.play", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, type=non_empty, help="checkpoint.pt or its run directory")
    args = parser.parse_args(argv)
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print("error: no display (DISPLAY is unset), so the interactive viewer cannot open. "
              f"Render a video instead: python -m arm_mj.video --checkpoint {args.checkpoint}", file=sys.stderr)
        return 2

    from arm_mj.render.gl import ignore_gl_setting

    # The viewer opens its own window: MUJOCO_GL (off-screen) is not used, and a value that
    # dm_control's import refuses (MUJOCO_GL=EGL) must not stop the demo.
    ignore_gl_setting()

    import mujoco.viewer

    from arm_mj.env.models import ModelError
    from arm_mj.run.checkpoint import CheckpointError
    from arm_mj.run.demo import PlayLoop
    from arm_mj.run.policy import load_policy

    try:
        policy, env, _ = load_policy(args.checkpoint)
    except (CheckpointError, ModelError, ValueError) as err:
        print(f"error: {one_line(err)}", file=sys.stderr)
        return 2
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
    # No side panels: the arm, the goal and the overlay fill the window.
    with mujoco.viewer.launch_passive(physics.model.ptr, physics.data.ptr, key_callback=on_key,
                                      show_left_ui=False, show_right_ui=False) as viewer:
        framed = loop.camera()
        # The viewer sets its default free camera once it has the model: the framed top view
        # replaces it after the first sync, not before.
        viewer.sync()
        with viewer.lock():
            viewer.cam.type = framed.type
            viewer.cam.lookat[:] = framed.lookat
            viewer.cam.distance, viewer.cam.elevation, viewer.cam.azimuth = framed.distance, framed.elevation, framed.azimuth
        while viewer.is_running():
            started = time.perf_counter()
            with viewer.lock():
                loop.tick()
            # set_texts takes the viewer's lock itself: inside lock() it would wait forever.
            viewer.set_texts((mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT, *loop.overlay()))
            viewer.sync()
            time.sleep(max(0.0, physics.control_dt - (time.perf_counter() - started)))
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
