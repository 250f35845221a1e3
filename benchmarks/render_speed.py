"""Off-screen render speed: frames per second of arm_mj.env.frames.FrameRenderer.

    python -m benchmarks.render_speed [--frames 300] [--width 320 --height 240]

Uses MUJOCO_GL if set, else EGL then OSMesa (and says which); the arm moves
between frames, so every frame is a fresh scene. Median of 5 timings.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from arm_mj.run.cli_support import OneLineParser, positive_int, reports_errors

TIMINGS = 5


@reports_errors
def main(argv=None) -> int:
    parser = OneLineParser(prog="python -m benchmarks.render_speed", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=positive_int, default=300, help="frames per timing (default 300)")
    parser.add_argument("--width", type=positive_int, default=320, help="pixels (default 320)")
    parser.add_argument("--height", type=positive_int, default=240, help="pixels (default 240)")
    parser.add_argument("--model", default="three_link", help="a bundled arm or an MJCF file (default three_link)")
    args = parser.parse_args(argv)

    from arm_mj.render.gl import choose_gl_backend

    backend = choose_gl_backend()
    from arm_mj.env.gym_env import make_env
    from arm_mj.env.frames import FrameRenderer

    env = make_env(args.model, "torque")
    env.reset(seed=0)
    physics = env.unwrapped.physics
    rng = np.random.default_rng(0)
    rates = []
    with FrameRenderer(physics.model.ptr, args.width, args.height) as renderer:
        for _ in range(TIMINGS):
            start = time.perf_counter()
            for _ in range(args.frames):
                env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
                renderer.render(physics.data.ptr)
            rates.append(args.frames / (time.perf_counter() - start))
    env.close()
    print(f"| back-end | size | frames/s (median of {TIMINGS} x {args.frames}, env step included) |")
    print("|---|---|---:|")
    print(f"| {backend} | {args.width}x{args.height} | {statistics.median(rates):.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
