"""A user's own arm by path, end to end: a 4-link MJCF written by hand from
assets/README.md's requirements trains, evaluates, renders and plays; each missing
requirement is refused with the error that names it."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from arm_mj import evaluate as evaluate_cli
from arm_mj import video as video_cli
from arm_mj.env.models import ModelError, load_arm
from arm_mj.run.demo import PlayLoop
from arm_mj.run.policy import load_policy

ARM = Path(__file__).parent / "data" / "users_four_link.xml"
TINY = ["--actor-hidden", "32", "--critic-hidden", "32", "--batch-size", "32", "--learning-starts", "100",
        "--eval-episodes", "2", "--no-progress", "--num-envs", "2"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("user") / "run"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    result = subprocess.run([sys.executable, "-m", "arm_mj.train", "--model", str(ARM), "--mode", "torque",
                             "--total-steps", "400", "--eval-every", "200", "--out", str(out), *TINY],
                            env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return out


def test_the_hand_written_arm_is_read_as_written():
    arm = load_arm(ARM, "torque")
    assert arm.joint_names == ("j1", "j2", "j3", "j4")
    np.testing.assert_allclose(arm.link_lengths, [0.15, 0.12, 0.08, 0.05], atol=1e-12)
    assert arm.model.nu == 4 and np.all(arm.model.actuator_gear[:, 0] == 0.3)  # the fallback motor numbers


def test_it_trains_with_the_time_limit_and_observation_for_four_links(trained):
    config = json.loads((trained / "config.json").read_text())
    assert Path(config["run"]["model"]) == ARM.resolve()
    summary = json.loads((trained / "summary.json").read_text())
    assert summary["total_steps"] == 400 and summary["final_eval"]["step"] == 400
    policy, env, _ = load_policy(trained)
    assert env.observation_space.shape == (4 * 4 + 1 + 4,) and env.spec.max_episode_steps == 400
    env.close()


def test_it_evaluates_renders_and_plays(trained, tmp_path, capsys):
    assert evaluate_cli.main(["--checkpoint", str(trained), "--episodes", "2", "--out", str(tmp_path / "e.json")]) == 0
    assert json.loads((tmp_path / "e.json").read_text())["episodes"] == 2

    clip = tmp_path / "arm.gif"
    assert video_cli.main(["--checkpoint", str(trained), "--episodes", "1", "--width", "160", "--height", "120",
                           "--out", str(clip)]) == 0
    frames = iio.imread(clip)
    assert frames.shape[1:3] == (120, 160)
    # Framed from the reach (0.4 m): the arm's grey links (the file gives no colour) are in view.
    last = frames[-1][..., :3].astype(int)
    assert (last.min(axis=-1) > 120).mean() > 0.002

    policy, env, _ = load_policy(trained)
    loop = PlayLoop(env, policy)
    loop.reset(seed=0)
    for _ in range(3):
        info = loop.tick()
    assert info["distance"] >= 0 and "step\ndistance\nhold" in loop.overlay()[0]
    env.close()


@pytest.mark.parametrize("old, new, message", [
    ('<site name="finger"', '<site name="tip"', "no site named 'finger'"),
    ('mocap="true"', 'mocap="false"', "'target' is not a mocap body"),
    ('<body name="target" mocap="true" pos="0.2 0.1 0">', '<body name="goal" mocap="true" pos="0.2 0.1 0">',
     "body 'target' is missing"),
    ('<joint name="j3" type="hinge"', '<joint name="j3" type="slide"', "joint 'j3' is a mjJNT_SLIDE, not a hinge"),
    ('<joint name="j2" type="hinge" axis="0 0 1"', '<joint name="j2" type="hinge" axis="1 0 0"', "not z"),
    ('<joint name="j4" type="hinge"', '<joint type="hinge"', "every joint must be named"),
    ('<geom type="capsule" fromto="0 0 0 0.05 0 0" size="0.01" contype="0" conaffinity="0"/>\n            <site name="finger" pos="0.05 0 0"',
     '<geom type="capsule" fromto="0 0 0 0.05 0 0" size="0.01" contype="0" conaffinity="0"/>\n            <site name="finger" pos="0 0 0"',
     "sit at the same point"),
])
def test_each_missing_requirement_is_named(tmp_path, old, new, message):
    text = ARM.read_text()
    assert text.count(old) == 1
    path = tmp_path / "arm.xml"
    path.write_text(text.replace(old, new))
    with pytest.raises(ModelError, match=re.escape(message)) as err:
        load_arm(path, "torque")
    assert str(path) in str(err.value)


def test_a_ten_metre_link_is_framed_like_the_tutorials_arm(tmp_path):
    from arm_mj.env.frames import FrameRenderer
    from arm_mj.env.physics import ArmPhysics

    # A 10 m link as thick as a real one would be: a 1 cm capsule would be under a pixel wide.
    text = ARM.read_text().replace('fromto="0 0 0 0.15 0 0" size="0.01"', 'fromto="0 0 0 10 0 0" size="0.3"').replace(
        '<body name="link2" pos="0.15 0 0">', '<body name="link2" pos="10 0 0">')
    path = tmp_path / "long.xml"
    path.write_text(text)
    arm = load_arm(path, "kinematic")
    assert arm.reach == pytest.approx(10.25)
    physics = ArmPhysics.from_arm(arm)
    physics.forward()
    with FrameRenderer(physics.model.ptr, 160, 120, camera="top", reach=arm.reach) as renderer:
        frame = renderer.render(physics.data.ptr).astype(int)
    columns = np.flatnonzero((frame.min(axis=-1) > 120).any(axis=0))
    # The stretched arm runs from the base (the centre) along +x, most of the way to the edge:
    # the frame's half-width is 1.6 reaches.
    assert columns.min() >= 75 and columns.max() - 80 > 0.5 * 80 / 1.6
