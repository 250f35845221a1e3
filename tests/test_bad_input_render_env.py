"""Bad input to the rendering CLIs, the GL setting and the env's arguments: one line on
stderr, `error: ...`, exit status 2, no traceback, nothing left on disk; library code
raises ValueError / RenderError naming the problem and the fix."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import arm_mj  # noqa: F401
from arm_mj.env import dm_environment
from arm_mj.env.frames import FrameRenderer, RenderError
from arm_mj.env.gym_env import make_env
from arm_mj.render import gl, recording

ROOT = Path(__file__).resolve().parent.parent
TINY = ["--policy", "zero", "--episodes", "1", "--width", "64", "--height", "48"]


def _listing(folder: Path) -> list[tuple[str, int]]:
    return sorted((str(p.relative_to(folder)), p.stat().st_size if p.is_file() else -1) for p in folder.rglob("*"))


def _cli(module, args, cwd, env_changes=None, pythonpath=()):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*map(str, pythonpath), str(ROOT), env.get("PYTHONPATH", "")])
    for key, value in (env_changes or {}).items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)


def _assert_one_line_error(result, keyword):
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()  # a progress bar's carriage returns would count as lines too
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    assert keyword.lower() in lines[0].lower(), lines[0]
    return lines[0]


@pytest.fixture
def work(tmp_path):
    """A folder to run the CLI in, holding a directory, a plain file and a corrupt checkpoint."""
    folder = tmp_path / "work"
    (folder / "adir").mkdir(parents=True)
    (folder / "adir.mp4").mkdir()
    (folder / "afile").write_text("not a directory")
    (folder / "broken_run").mkdir()
    (folder / "broken_run" / "checkpoint.pt").write_bytes(b"not a checkpoint")
    return folder


# (id, arguments after the tiny defaults (later ones win), environment changes, keyword in the message)
# Checked before the GL back-end is chosen and before anything is loaded:
EARLY = [
    ("webm", ["--out", "x.webm"], None, ".mp4 or .gif"),
    ("no-extension", ["--out", "video"], None, ".mp4 or .gif"),
    ("out-is-a-directory", ["--out", "adir"], None, "is a directory"),
    ("out-is-a-directory-named-mp4", ["--out", "adir.mp4"], None, "is a directory"),
    ("parent-is-a-file", ["--out", "afile/x.mp4"], None, "is a file"),
    ("fps-zero", ["--fps", "0", "--out", "x.mp4"], None, "--fps"),
    ("fps-negative", ["--fps", "-2", "--out", "x.mp4"], None, "--fps"),
    ("fps-nan", ["--fps", "nan", "--out", "x.mp4"], None, "--fps"),
    ("episodes-zero", ["--episodes", "0", "--out", "x.mp4"], None, "--episodes"),
    ("width-zero", ["--width", "0", "--out", "x.mp4"], None, "--width"),
    ("seed-negative", ["--seed", "-1", "--out", "x.mp4"], None, "--seed"),
    ("ffmpeg-exe-missing", ["--out", "x.mp4"], {"IMAGEIO_FFMPEG_EXE": "/nonexistent/ffmpeg"}, "ffmpeg"),
    ("mujoco-gl-upper-case", ["--out", "x.mp4"], {"MUJOCO_GL": "EGL"}, "set MUJOCO_GL=egl"),
    ("mujoco-gl-bogus", ["--out", "x.mp4"], {"MUJOCO_GL": "bogus"}, "MUJOCO_GL=bogus is not one of egl"),
    # argparse's own errors, one line each (the unknown --policy already failed with status 2 before)
    ("width-not-an-int", ["--width", "1.5", "--out", "x.mp4"], None, "invalid int value"),
    ("unknown-policy", ["--policy", "bogus", "--out", "x.mp4"], None, "invalid choice"),
    ("unknown-option", ["--bogus", "--out", "x.mp4"], None, "unrecognized arguments"),
    ("policy-and-checkpoint", ["--checkpoint", "broken_run", "--out", "x.mp4"], None, "not allowed with"),
]
# Checked once the model or checkpoint is loaded, before the first frame (each run imports MuJoCo: a few kept):
LOADED = [
    ("width-beyond-offscreen-buffer", ["--width", "10000", "--out", "x.mp4"], None, "offwidth"),
    ("unknown-camera", ["--camera", "nope", "--out", "x.mp4"], None, "no camera named 'nope'"),
    ("unknown-model", ["--model", "nope", "--out", "x.mp4"], None, "no arm model 'nope'"),
]


@pytest.mark.parametrize("args, env_changes, keyword", [c[1:] for c in EARLY], ids=[c[0] for c in EARLY])
def test_video_cli_refuses_bad_input_before_loading_anything(work, args, env_changes, keyword):
    before = _listing(work)
    result = _cli("arm_mj.video", TINY + args, work, env_changes)
    line = _assert_one_line_error(result, keyword)
    if "--help" not in line:  # not an argparse error: no GL back-end was even probed
        assert result.stdout == ""
    assert _listing(work) == before


@pytest.mark.parametrize("args, env_changes, keyword", [c[1:] for c in LOADED], ids=[c[0] for c in LOADED])
def test_video_cli_refuses_bad_input_before_the_first_frame(work, args, env_changes, keyword):
    before = _listing(work)
    result = _cli("arm_mj.video", TINY + args, work, env_changes)
    line = _assert_one_line_error(result, keyword)
    # The progress bar starts with the first episode: one line on stderr means no frame was rendered.
    assert "rendering:" not in result.stderr and "wrote" not in result.stdout
    assert "apt-get" not in line and "libEGL" not in line  # a size or camera is not a missing GL library
    assert _listing(work) == before


def test_video_cli_corrupt_checkpoint_is_one_line(work):
    before = _listing(work)
    result = _cli("arm_mj.video", ["--checkpoint", "broken_run", "--episodes", "1", "--out", "x.mp4"], work)
    _assert_one_line_error(result, "corrupt")
    assert _listing(work) == before


def test_video_cli_mp4_without_imageio_ffmpeg(work, tmp_path):
    fake = tmp_path / "fake_site"
    fake.mkdir()
    (fake / "imageio_ffmpeg.py").write_text("raise ImportError('imageio_ffmpeg is not installed here')\n")
    before = _listing(work)
    result = _cli("arm_mj.video", TINY + ["--out", "x.mp4"], work, pythonpath=[fake])
    line = _assert_one_line_error(result, "imageio-ffmpeg")
    assert ".gif" in line and result.stdout == ""
    assert _listing(work) == before


UNWRITABLE = [
    pytest.param("chmod", marks=pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                                                   reason="root may write into a read-only directory")),
    pytest.param("procfs", marks=pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="no /proc")),
]


@pytest.mark.parametrize("kind", UNWRITABLE)
def test_video_cli_refuses_an_unwritable_directory(work, kind):
    if kind == "chmod":
        target = work / "readonly"
        target.mkdir()
        target.chmod(0o555)
        out = target / "sub" / "x.mp4"
    else:
        out = Path("/proc/arm_mj_video_test/x.mp4")  # a file system that takes no new files, even from root
    before = _listing(work)
    try:
        result = _cli("arm_mj.video", TINY + ["--out", str(out)], work)
    finally:
        if kind == "chmod":
            target.chmod(0o755)
    _assert_one_line_error(result, "not writable")
    assert result.stdout == ""
    assert _listing(work) == before


def test_play_cli_errors_are_one_line(work):
    for args, env_changes, keyword in [
        ([], None, "required: --checkpoint"),
        (["--checkpoint", "x", "--bogus"], None, "unrecognized arguments"),
        (["--checkpoint", "nowhere"], {"DISPLAY": None, "WAYLAND_DISPLAY": None}, "python -m arm_mj.video"),
        # A display, and a MUJOCO_GL that dm_control's import refuses: the viewer never reads it.
        (["--checkpoint", "nowhere"], {"DISPLAY": None, "WAYLAND_DISPLAY": "wayland-test", "MUJOCO_GL": "EGL",
                                       "PYOPENGL_PLATFORM": None}, "no checkpoint at nowhere"),
    ]:
        before = _listing(work)
        result = _cli("arm_mj.play", args, work, env_changes)
        _assert_one_line_error(result, keyword)
        assert _listing(work) == before


# --- the GL setting ---------------------------------------------------------------------------


@pytest.mark.parametrize("value, fix", [("EGL", "egl"), ("Egl", "egl"), ("OSMESA", "osmesa"), ("bogus", "egl"),
                                        ("off", "egl"), ("1", "egl"), ("glx", "egl")])
def test_choose_gl_backend_refuses_what_dm_control_would(monkeypatch, value, fix):
    monkeypatch.setenv("MUJOCO_GL", value)
    probed = []
    with pytest.raises(RenderError) as err:
        gl.choose_gl_backend(announce=lambda msg: None, probe=probed.append)
    assert str(err.value).startswith(f"MUJOCO_GL={value} is not one of egl, osmesa, glfw (lower case): "
                                     f"set MUJOCO_GL={fix}")
    assert probed == []  # refused before any probe
    assert os.environ["MUJOCO_GL"] == value


@pytest.mark.parametrize("value", ["egl", "osmesa", "glfw"])
def test_choose_gl_backend_keeps_a_valid_setting(monkeypatch, value):
    monkeypatch.setenv("MUJOCO_GL", value)
    assert gl.choose_gl_backend(announce=lambda msg: None, probe=lambda backend: None) == value


@pytest.mark.parametrize("value, removed", [
    ("bogus", True), ("EGL", True), ("Egl", True), (" egl", True), ("glx", True),  # mujoco or dm_control refuses
    ("egl", False), ("osmesa", False), ("glfw", False), ("off", False), ("disable", False), ("0", False),
    ("1", False), ("", False),
])
def test_ignore_gl_setting_removes_only_values_an_import_would_refuse(value, removed):
    environ = {"MUJOCO_GL": value, "OTHER": "kept"}
    assert gl.ignore_gl_setting(environ) == (value if removed else None)
    assert environ == ({"OTHER": "kept"} if removed else {"MUJOCO_GL": value, "OTHER": "kept"})
    assert gl.ignore_gl_setting({}) is None


_QUIET_ENV = (
    "import sys; import arm_mj; assert 'mujoco' not in sys.modules and 'dm_control' not in sys.modules; "
    "{before}import gymnasium as gym; env = gym.make('arm_mj/TwoLinkTorque-v0'); env.reset(seed=0); "
    "env.step(env.action_space.sample()); print('ok')"
)


@pytest.mark.parametrize("mujoco_gl", [None, "bogus"])
def test_a_run_that_never_renders_prints_nothing_on_stderr(mujoco_gl):
    # No DISPLAY: dm_control's import tries GLFW and glfw warns; MUJOCO_GL=bogus would make the import raise.
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL",
                                                             "PYOPENGL_PLATFORM")}
    before = ""
    if mujoco_gl is not None:
        env["MUJOCO_GL"] = mujoco_gl
        before = "from arm_mj.render.gl import ignore_gl_setting; assert ignore_gl_setting() == 'bogus'; "
    env["PYTHONPATH"] = str(ROOT)
    result = subprocess.run([sys.executable, "-c", _QUIET_ENV.format(before=before)], env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout == "ok\n"
    assert result.stderr == ""


def test_the_glfw_filter_is_narrow():
    code = (
        "import warnings, arm_mj\n"
        "warnings.warn_explicit(\"(65550) b'X11: The DISPLAY environment variable is missing'\", UserWarning,"
        " 'glfw/__init__.py', 1, module='glfw')\n"
        "warnings.warn_explicit(\"(65544) b'X11: another glfw error'\", UserWarning, 'glfw/__init__.py', 2,"
        " module='glfw')\n"
        "warnings.warn_explicit('The DISPLAY environment variable is missing', UserWarning, 'mine.py', 3,"
        " module='mine')\n"
    )
    result = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=str(ROOT)),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "65550" not in result.stderr  # only glfw's missing-DISPLAY warning is ignored
    assert "another glfw error" in result.stderr and "mine.py" in result.stderr


# --- frames and video files (library) --------------------------------------------------------


@pytest.fixture(scope="module")
def model():
    env = make_env("two_link", "kinematic")
    yield env.unwrapped.physics.model.ptr
    env.close()


@pytest.mark.parametrize("width, height, message", [
    (10000, 48, r"larger than the model's off-screen buffer 1280x960.*<visual><global offwidth=\"10000\""),
    (64, 1000, r"offheight=\"1000\""),
    (1.5, 48, "frame width must be a positive integer"),
    (0, 48, "frame width must be a positive integer"),
    (64, -1, "frame height must be a positive integer"),
    (True, 48, "frame width must be a positive integer"),
])
def test_frame_renderer_refuses_sizes_as_values_not_as_missing_gl(model, width, height, message):
    with pytest.raises(ValueError, match=message) as err:
        FrameRenderer(model, width=width, height=height)
    assert not isinstance(err.value, RenderError) and "apt-get" not in str(err.value)


def test_frame_renderer_unknown_camera(model):
    with pytest.raises(ValueError, match="no camera named 'side' in the model; it has: top, perspective"):
        FrameRenderer(model, width=64, height=48, camera="side")


@pytest.mark.parametrize("name, message", [
    ("x.webm", r"name the file \.mp4 or \.gif"), ("x", "no extension"), ("new/deeper/x.avi", r"\.mp4 or \.gif"),
])
def test_check_video_path_refuses_and_creates_nothing(tmp_path, name, message):
    with pytest.raises(ValueError, match=message):
        recording.check_video_path(tmp_path / name)
    with pytest.raises(ValueError, match=message):
        recording.write_frames([np.zeros((8, 8, 3), np.uint8)], tmp_path / name, 10)
    assert list(tmp_path.iterdir()) == []


def test_check_video_path_accepts_a_new_directory_without_making_it(tmp_path):
    assert recording.check_video_path(tmp_path / "a" / "b" / "x.gif") == tmp_path / "a" / "b" / "x.gif"
    assert list(tmp_path.iterdir()) == []


def test_check_video_path_refuses_a_directory_os_access_calls_unwritable(tmp_path, monkeypatch):
    monkeypatch.setattr(recording.os, "access", lambda path, mode: False)
    with pytest.raises(ValueError, match=f"the directory {tmp_path} is not writable; choose a writable path"):
        recording.check_video_path(tmp_path / "new" / "x.gif")
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_no_file_and_no_new_directory(tmp_path, monkeypatch):
    import imageio.v2 as imageio

    def half_written(target, frames, **kwargs):
        if hasattr(target, "write"):  # encoded in memory first
            target.write(b"GIF89a truncated")
        else:
            Path(target).write_bytes(b"GIF89a truncated")
        raise OSError("No space left on device")

    monkeypatch.setattr(imageio, "mimsave", half_written)
    with pytest.raises(OSError, match="No space"):
        recording.write_frames([np.zeros((8, 8, 3), np.uint8)], tmp_path / "new" / "x.gif", 10)
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "old.gif").write_bytes(b"the previous video")
    with pytest.raises(OSError):
        recording.write_frames([np.zeros((8, 8, 3), np.uint8)], tmp_path / "old.gif", 10)
    assert [p.name for p in tmp_path.iterdir()] == ["old.gif"]
    assert (tmp_path / "old.gif").read_bytes() == b"the previous video"  # kept, not half overwritten


@pytest.mark.parametrize("fps", [0, -1, math.nan, math.inf])
def test_write_frames_refuses_a_bad_fps(tmp_path, fps):
    with pytest.raises(ValueError, match="fps must be a positive number"):
        recording.write_frames([np.zeros((8, 8, 3), np.uint8)], tmp_path / "x.gif", fps)
    assert list(tmp_path.iterdir()) == []


def test_gif_frames_last_one_over_fps(tmp_path):
    from PIL import Image

    frames = [np.random.default_rng(i).integers(0, 255, (8, 8, 3), dtype=np.uint8) for i in range(3)]
    with Image.open(recording.write_frames(frames, tmp_path / "x.gif", 25)) as gif:
        gif.seek(1)
        assert gif.info["duration"] == 40  # ms; it was 1 / fps read as milliseconds, i.e. 0
    assert [p.name for p in tmp_path.iterdir()] == ["x.gif"]  # no partial file left beside it


# --- env arguments -----------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, message", [
    (dict(goal_mode="fixed", goal=(math.nan, 0.0)), r"goal \(nan, 0.0\) contains NaN or infinity"),
    (dict(goal_mode="random", goal=(0.0, math.inf)), "contains NaN or infinity"),
    (dict(goal_mode="fixed", goal=(0.1, 0.0, 0.0)), r"goal must be two numbers \(x, y\)"),
    (dict(goal_mode="fixed", goal=(0.1,)), "goal must be two numbers"),
    (dict(goal_mode="fixed", goal="here"), "goal must be two numbers"),
    (dict(goal_mode="moving", goal_speed=math.nan), "goal_speed must be a finite number > 0 for goal_mode 'moving'"),
    (dict(goal_mode="moving", goal_speed=0.0), "goal_speed must be a finite number > 0"),
    (dict(goal_mode="moving", goal_speed=-0.05), "goal_speed must be a finite number > 0"),
    (dict(goal_mode="random", goal_speed=math.inf), "goal_speed must be a finite number >= 0"),
    (dict(goal_mode="random", goal_speed=-1.0), "goal_speed must be a finite number >= 0"),
    (dict(goal_speed="fast"), "goal_speed must be a number"),
    (dict(hold_steps=1.5), "hold_steps must be a whole number of steps, got 1.5"),
    (dict(hold_steps=True), "hold_steps must be a whole number of steps, got True"),
    (dict(hold_steps=-1), "hold_steps must be >= 0"),
    (dict(control_dt=math.nan), "control_dt must be a finite number of seconds, got nan"),
    (dict(control_dt=math.inf), "control_dt must be a finite number of seconds"),
    (dict(control_dt=0.0), "control_dt must be positive"),
    (dict(physics_dt=math.nan), "physics_dt must be a finite number of seconds"),
    (dict(physics_dt=0.2), r"physics_dt must be in \(0, control_dt=0.1\]"),
    (dict(goal_mode="bogus"), "unknown goal_mode 'bogus'"),
    (dict(reward="bogus"), "unknown reward 'bogus'"),
])
def test_env_arguments_are_checked_where_they_enter(kwargs, message):
    with pytest.raises(ValueError, match=message):
        dm_environment.load("two_link", "torque", **kwargs)


def test_nan_physics_dt_is_refused_in_the_kinematic_mode_too():
    with pytest.raises(ValueError, match="physics_dt must be a finite number"):
        dm_environment.load("two_link", "kinematic", physics_dt=math.nan)


def test_gym_make_reports_the_same_errors():
    import gymnasium as gym

    with pytest.raises(ValueError, match="contains NaN or infinity"):
        gym.make("arm_mj/TwoLinkKinematic-v0", goal_mode="fixed", goal=(math.nan, math.nan))


@pytest.mark.parametrize("model, goal, message", [
    ("two_link", (0.3, 0.0), r"fixed goal \(0.3, 0.0\) is 0.300 m from the base, outside the reachable annulus "
                             r"0.03\d m <= r <= 0.200 m of this arm"),
    ("two_link", (0.21, 0.0), r"is 0.210 m from the base, outside the reachable annulus"),
    ("two_link", (0.15, 0.15), r"is 0.212 m from the base"),  # inside the 2R square, beyond the reach
    ("two_link", (0.01, 0.0), r"is 0.010 m from the base, outside the reachable annulus 0.03\d m"),  # the hole
    ("two_link", (0.5, 0.0), "outside the square of side 2R"),  # beyond the 2R square: the message says so too
    ("three_link", (0.31, 0.0), r"0.310 m from the base, outside the reachable annulus 0.00\d m <= r <= 0.300 m"),
])
def test_fixed_goal_outside_the_reachable_annulus_is_refused(model, goal, message):
    with pytest.raises(ValueError, match=message) as err:
        dm_environment.load(model, "kinematic", goal_mode="fixed", goal=goal)
    assert str(err.value).endswith("place it inside")


@pytest.mark.parametrize("model, goal", [
    ("two_link", (-0.1, -0.1)),  # the tutorial's goal, 0.141 m from the base
    ("two_link", (0.0, 0.19)), ("two_link", (0.04, 0.0)), ("three_link", (0.29, 0.0)), ("three_link", (0.01, 0.0)),
])
def test_reachable_fixed_goals_are_accepted(model, goal):
    env = dm_environment.load(model, "kinematic", goal_mode="fixed", goal=goal)
    env.reset()
    np.testing.assert_allclose(env.physics.target(), goal)
    assert env.task.r_min <= math.hypot(*goal) <= env.task.r_max


def test_valid_edge_values_stay_accepted():
    dm_environment.load("two_link", "torque", goal_speed=0.0, hold_steps=np.int64(0))  # not moving: 0 m/s is fine
    dm_environment.load("two_link", "torque", control_dt=0.1, physics_dt=0.1)
