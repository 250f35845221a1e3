"""Roll out a policy and write an MP4 or GIF, headless.

    python -m arm_mj.video --checkpoint runs/two_link-kinematic-random-s0 [--episodes 3] [--out arm.mp4]
    python -m arm_mj.video --policy random --model three_link --mode torque
    python -m arm_mj.video --checkpoint RUN_A --side-by-side RUN_B      # same goals, two policies
    python -m arm_mj.video --policy zero --side-by-side torque           # kinematic next to torque

Frames carry the step, the distance to the goal and the hold progress toward
the hold rule; the goal square turns green while the finger is on it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from arm_mj.evaluation import EVAL_SEED


def _overlay(frame: np.ndarray, lines: list[str], hold: int, hold_steps: int, title: str | None) -> np.ndarray:
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    x, y = 6, 4
    if title:
        draw.text((x, y), title, fill=(255, 255, 255))
        y += 14
    for line in lines:
        draw.text((x, y), line, fill=(255, 255, 255))
        y += 12
    # Hold progress toward the hold rule (hold_steps + 1 consecutive on-goal steps).
    width = image.width - 12
    bar_y = image.height - 12
    draw.rectangle((x, bar_y, x + width, bar_y + 6), outline=(200, 200, 200))
    filled = int(width * min(hold / (hold_steps + 1), 1.0))
    if filled:
        draw.rectangle((x, bar_y, x + filled, bar_y + 6), fill=(60, 210, 90))
    return np.asarray(image)


class EpisodeRecorder:
    """Collects annotated frames of one env's episodes; pass `record` as `on_step`."""

    def __init__(self, env, width=320, height=240, camera="top", title=None):
        from arm_mj.render import FrameRenderer

        self.env = env.unwrapped
        self.renderer = FrameRenderer(self.env.physics.model.ptr, width=width, height=height, camera=camera)
        self.title = title
        self.frames: list[np.ndarray] = []

    def record(self, env, obs, info) -> None:
        task = self.env.task
        frame = self.renderer.render(self.env.physics.data.ptr, on_goal=task.on_goal)
        lines = [f"step {task.steps}", f"distance {100 * task.distance:.1f} cm"]
        if task.goal_mode != "moving":
            lines.append(f"hold {task.hold}/{task.hold_steps + 1}" + ("  done" if task.succeeded else ""))
        self.frames.append(_overlay(frame, lines, task.hold, task.hold_steps, self.title))

    def close(self) -> None:
        self.renderer.close()


def _rollout_frames(env, policy, episodes: int, seed: int, width, height, camera, title, progress=None):
    from arm_mj.evaluation import run_episode

    recorder = EpisodeRecorder(env, width, height, camera, title)
    try:
        per_episode = []
        for i in range(episodes):
            start = len(recorder.frames)
            run_episode(env, policy, seed + i, on_step=recorder.record)
            per_episode.append(recorder.frames[start:])
            if progress is not None:
                progress.update(1)
        return per_episode
    finally:
        recorder.close()


def write_frames(frames: list[np.ndarray], path: str | Path, fps: float) -> Path:
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)
    else:
        # macro_block_size=1 keeps odd sizes; yuv420p plays everywhere.
        imageio.mimsave(path, frames, fps=fps, codec="libx264", macro_block_size=1, pixelformat="yuv420p")
    return path


def write_policy_video(env, policy, path, episodes: int = 2, seed: int = EVAL_SEED, width=320, height=240,
                       camera="top", fps=None) -> Path:
    """Render `episodes` greedy episodes of `policy` on `env` (the held-out goals) into `path`."""
    clips = _rollout_frames(env, policy, episodes, seed, width, height, camera, None)
    return write_frames([f for clip in clips for f in clip], path, fps or env.metadata["render_fps"])


def side_by_side(left: list[list[np.ndarray]], right: list[list[np.ndarray]]) -> list[np.ndarray]:
    """Join two sets of episodes frame by frame; the shorter episode holds its last frame."""
    frames = []
    for a, b in zip(left, right):
        for t in range(max(len(a), len(b))):
            frames.append(np.concatenate([a[min(t, len(a) - 1)], b[min(t, len(b) - 1)]], axis=1))
    return frames


def _policy_source(spec: str, model: str, mode: str, goal_mode: str):
    """(policy, env, label) for a checkpoint path, 'random', 'zero', or (for the
    second half of a side-by-side) an actuator mode name with the same policy kind."""
    from arm_mj.evaluate import load_policy
    from arm_mj.gym_env import make_env

    if spec in ("random", "zero"):
        env = make_env(model, mode, goal_mode=goal_mode)
        n = env.action_space.shape[0]
        if spec == "zero":
            return (lambda obs: np.zeros(n, dtype=np.float32)), env, f"{Path(model).stem} {mode}: zero policy"
        rng = np.random.default_rng(0)
        return (lambda obs: rng.uniform(-1, 1, n).astype(np.float32)), env, f"{Path(model).stem} {mode}: random"
    policy, env, cfg = load_policy(spec)
    return policy, env, f"{Path(cfg.model).stem} {cfg.mode}: {Path(spec).name}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m arm_mj.video", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="checkpoint.pt or its run directory")
    source.add_argument("--policy", choices=("random", "zero"), help="a policy that needs no checkpoint")
    parser.add_argument("--model", default="two_link", help="arm for --policy (default two_link)")
    parser.add_argument("--mode", default="kinematic", help="actuator mode for --policy (default kinematic)")
    parser.add_argument("--goal-mode", default="random", help="goal mode for --policy (default random)")
    parser.add_argument("--side-by-side", metavar="CHECKPOINT_OR_MODE",
                        help="a second checkpoint, or with --policy an actuator mode, rendered beside the first")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help="first episode's reset seed (default: the held-out set)")
    parser.add_argument("--out", default=None, help="output .mp4 or .gif (default: videos/<name>.mp4)")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--camera", default="top", help="top or perspective")
    parser.add_argument("--fps", type=float, default=None, help="frames per second (default: real time, 1/dt)")
    args = parser.parse_args(argv)

    from arm_mj.render import RenderError, choose_gl_backend

    try:
        choose_gl_backend()
        return _render(args)
    except RenderError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


def _render(args) -> int:
    from tqdm import tqdm

    first = args.checkpoint or args.policy
    sources = [_policy_source(first, args.model, args.mode, args.goal_mode)]
    if args.side_by_side:
        second = args.side_by_side
        if args.policy and second in ("kinematic", "position", "torque"):
            sources.append(_policy_source(args.policy, args.model, second, args.goal_mode))
        else:
            sources.append(_policy_source(second, args.model, args.mode, args.goal_mode))
    name = "_vs_".join(label.split(":")[0].replace(" ", "-") for _, _, label in sources)
    out = Path(args.out or f"videos/{name}.mp4")
    with tqdm(total=args.episodes * len(sources), unit="episode", desc="rendering") as bar:
        clips = [
            _rollout_frames(env, policy, args.episodes, args.seed, args.width, args.height, args.camera, label, bar)
            for policy, env, label in sources
        ]
    frames = [f for clip in clips[0] for f in clip] if len(clips) == 1 else side_by_side(*clips)
    fps = args.fps or sources[0][1].metadata["render_fps"]
    for _, env, _ in sources:
        env.close()
    write_frames(frames, out, fps)
    print(f"wrote {out} ({len(frames)} frames, {frames[0].shape[1]}x{frames[0].shape[0]}, {fps:g} fps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
