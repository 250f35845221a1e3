"""Off-screen rendering, the GL fallback message, video export, RecordVideo, the play loop."""

import os
import subprocess
import sys

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest

import arm_mj  # noqa: F401
from arm_mj.render import gl
from arm_mj.env.rollout import run_episode
from arm_mj.env.gym_env import make_env
from arm_mj.run.demo import PlayLoop
from arm_mj.env.frames import FrameRenderer, RenderError
from arm_mj.render.gl import choose_gl_backend


def test_goal_square_turns_green_on_goal():
    env = make_env("two_link", "kinematic")
    env.reset(seed=0, options={"joint_angles": [0.0, 0.0], "goal": (0.0, 0.12)})  # goal away from the arm
    physics = env.unwrapped.physics
    with FrameRenderer(physics.model.ptr, width=160, height=120) as renderer:
        off = renderer.render(physics.data.ptr, on_goal=False).astype(int)
        on = renderer.render(physics.data.ptr, on_goal=True).astype(int)
    changed = np.abs(off - on).sum(axis=2) > 30
    assert changed.sum() > 20  # the square's pixels, and only those, change
    assert changed.mean() < 0.05
    assert (on[changed][:, 1] > off[changed][:, 1]).all()  # greener
    env.close()


def test_gl_fallback_names_the_fix_when_no_backend_works(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    tried = []

    def broken(backend):
        tried.append(backend)
        return "libEGL.so.1: cannot open shared object file" if backend == "egl" else "no libOSMesa"

    with pytest.raises(RenderError) as err:
        choose_gl_backend(announce=lambda msg: None, probe=broken)
    assert tried == ["egl", "osmesa"]
    message = str(err.value)
    assert "libEGL.so.1" in message and "libosmesa6" in message and "MUJOCO_GL=osmesa" in message
    assert "MUJOCO_GL" not in os.environ  # nothing chosen when nothing works


def test_gl_fallback_takes_osmesa_when_egl_fails(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    said = []
    chosen = choose_gl_backend(announce=said.append, probe=lambda b: None if b == "osmesa" else "no EGL")
    assert chosen == "osmesa" and os.environ["MUJOCO_GL"] == "osmesa"
    assert "MUJOCO_GL=osmesa" in said[0]


def test_egl_really_works_here():
    # The probe runs a fresh interpreter, as an entry point would.
    assert gl.probe("egl") is None


def test_renderer_start_failure_is_a_clear_error(monkeypatch):
    import mujoco

    def no_context(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(mujoco, "Renderer", no_context)
    env = make_env("two_link", "torque")
    with pytest.raises(RenderError, match="apt-get install"):
        FrameRenderer(env.unwrapped.physics.model.ptr)
    env.close()


def _video_cli(*args):
    return subprocess.run([sys.executable, "-m", "arm_mj.video", *args], capture_output=True, text=True, timeout=300)


def test_video_cli_writes_an_mp4_that_decodes_with_the_expected_frames(tmp_path):
    out = tmp_path / "random.mp4"
    result = _video_cli("--policy", "random", "--model", "two_link", "--mode", "torque", "--episodes", "1",
                        "--width", "160", "--height", "120", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert f"wrote {out}" in result.stdout
    frames = iio.imread(out)
    # The same episode again, counted: the reset frame plus one per step.
    env = make_env("two_link", "torque")
    rng = np.random.default_rng(0)
    steps = run_episode(env, lambda o: rng.uniform(-1, 1, 2).astype(np.float32), seed=2_000_000_000).steps
    env.close()
    assert frames.shape == (steps + 1, 120, 160, 3)
    assert frames[0].std() > 10  # not blank
    assert np.abs(frames[0].astype(int) - frames[-1]).mean() > 0.5  # the arm moved


def test_side_by_side_gif_of_kinematic_and_torque(tmp_path):
    out = tmp_path / "pair.gif"
    result = _video_cli("--policy", "zero", "--mode", "kinematic", "--side-by-side", "torque", "--episodes", "1",
                        "--width", "96", "--height", "72", "--out", str(out))
    assert result.returncode == 0, result.stderr
    frames = iio.imread(out)
    assert frames.shape[1:3] == (72, 192)
    # Same goal, same start: with the zero policy both halves show the same scene.
    left, right = frames[0][:, :96, :3].astype(int), frames[0][:, 96:, :3].astype(int)
    assert np.abs(left - right)[20:].mean() < 2.0  # below the overlay's title line


def test_video_cli_says_how_to_fix_missing_opengl(tmp_path):
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa", LD_LIBRARY_PATH=str(tmp_path))
    probe = subprocess.run([sys.executable, "-c", gl._PROBE], env=env, capture_output=True)
    if probe.returncode == 0:
        pytest.skip("OSMesa works on this machine, so it cannot stand in for a broken back-end")
    result = subprocess.run([sys.executable, "-m", "arm_mj.video", "--policy", "zero", "--episodes", "1",
                             "--out", str(tmp_path / "x.mp4")], env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 2
    assert "cannot start off-screen rendering with MUJOCO_GL=osmesa" in result.stderr
    assert "apt-get install" in result.stderr and "Traceback" not in result.stderr


def test_record_video_wrapper_and_close(tmp_path):
    env = gym.make("arm_mj/TwoLinkKinematic-v0", render_mode="rgb_array", width=96, height=72)
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    for _ in range(30):
        env.step(env.action_space.sample())
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1
    assert iio.imread(videos[0]).shape[1:3] == (72, 96)


def _reaching_controller(env):
    """A stub policy from the observation alone: damped least-squares inverse kinematics."""
    task = env.unwrapped.task
    n, R = task.n, task.reach

    def policy(obs):
        points = np.vstack([[0.0, 0.0], obs[: 2 * n].reshape(n, 2) * R])
        error = obs[4 * n - 2 : 4 * n] * 2 * R
        lever = points[-1] - points[:-1]  # finger relative to each joint
        jacobian = np.stack([-lever[:, 1], lever[:, 0]])  # (2, n)
        step = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + 1e-4 * np.eye(2), error)
        return np.clip(5.0 * step, -1, 1).astype(np.float32)  # half the error per 0.1 s step

    return policy


def test_play_loop_tracks_a_scripted_moving_target():
    env = make_env("two_link", "kinematic")
    loop = PlayLoop(env, _reaching_controller(env), goal_speed=0.03)
    loop.reset(seed=1)
    loop.goal_mode = "moving"
    errors = [loop.tick()["distance"] for _ in range(400)]  # past the time limit: the demo never ends
    assert np.median(errors[-200:]) < 0.01
    assert max(errors[-200:]) < 0.02
    loop.paused = True
    before = env.unwrapped.physics.joint_angles().copy()
    loop.tick()
    np.testing.assert_array_equal(env.unwrapped.physics.joint_angles(), before)
    env.close()


def test_play_loop_follows_a_dragged_target():
    env = make_env("two_link", "kinematic")
    loop = PlayLoop(env, _reaching_controller(env))
    loop.reset(seed=2)
    for goal in [(0.1, 0.1), (-0.12, 0.05), (0.0, -0.15)]:
        loop.set_target(goal)  # as the mouse does between ticks
        for _ in range(60):
            info = loop.tick()
        assert info["distance"] < 0.01, goal
    env.close()


def test_play_loop_greens_the_goal_in_the_model_and_reports_the_hold():
    from arm_mj.env.frames import GOAL_RGBA, ON_GOAL_RGBA

    env = make_env("five_link", "kinematic")
    loop = PlayLoop(env, _reaching_controller(env))
    loop.reset(seed=1)
    model = env.unwrapped.physics.model.ptr
    target = model.geom("target").id
    np.testing.assert_allclose(model.geom_rgba[target], GOAL_RGBA)
    for _ in range(80):
        info = loop.tick()
    assert info["on_goal"]
    np.testing.assert_allclose(model.geom_rgba[target], ON_GOAL_RGBA)  # the viewer draws the model's colours
    labels, values = loop.overlay()
    assert labels.splitlines() == ["step", "distance", "hold", "goal"]
    assert values.splitlines()[0] == str(env.unwrapped.task.steps) and values.splitlines()[3] == "drag"
    camera = loop.camera()
    assert camera.elevation == -90 and camera.distance == pytest.approx(1.2 * 0.5 / np.tan(np.radians(22.5)))
    env.close()


def test_play_without_a_display_points_to_video(monkeypatch, capsys):
    from arm_mj import play

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert play.main(["--checkpoint", "whatever"]) == 2
    assert "python -m arm_mj.video" in capsys.readouterr().err

