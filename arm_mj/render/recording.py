"""Annotated episode videos, headless: frames carry the step, the distance to the
goal and the hold progress; the goal square turns green while the finger is on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from arm_mj.env.frames import FrameRenderer
from arm_mj.env.rollout import run_episode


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
        self.env = env.unwrapped
        self.renderer = FrameRenderer(self.env.physics.model.ptr, width=width, height=height, camera=camera)
        self.title = title
        self.frames: list[np.ndarray] = []

    def record(self, env, obs, info) -> None:
        task, physics = self.env.task, self.env.physics
        frame = self.renderer.render(physics.data.ptr, on_goal=task.on_goal(physics))
        lines = [f"step {task.steps}", f"distance {100 * task.distance(physics):.1f} cm"]
        if task.goal_mode != "moving":
            lines.append(f"hold {task.hold}/{task.hold_steps + 1}" + ("  done" if task.succeeded else ""))
        self.frames.append(_overlay(frame, lines, task.hold, task.hold_steps, self.title))

    def close(self) -> None:
        self.renderer.close()


def rollout_frames(env, policy, episodes: int, seed: int, width, height, camera, title, progress=None):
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


def write_policy_video(env, policy, path, seed: int, episodes: int = 2, width=320, height=240,
                       camera="top", fps=None) -> Path:
    """Render `episodes` episodes of `policy` on `env`, from reset(seed=seed) on, into `path`."""
    clips = rollout_frames(env, policy, episodes, seed, width, height, camera, None)
    return write_frames([f for clip in clips for f in clip], path, fps or env.metadata["render_fps"])


def side_by_side(left: list[list[np.ndarray]], right: list[list[np.ndarray]]) -> list[np.ndarray]:
    """Join two sets of episodes frame by frame; the shorter episode holds its last frame."""
    frames = []
    for a, b in zip(left, right):
        for t in range(max(len(a), len(b))):
            frames.append(np.concatenate([a[min(t, len(a) - 1)], b[min(t, len(b) - 1)]], axis=1))
    return frames
