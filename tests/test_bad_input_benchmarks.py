"""Bad input to the benchmark scripts and probes: each case exits with status 2 and exactly one
`error:` line naming the problem, without a traceback, before any work starts. In-process
calls of each script's main, so the whole corpus takes seconds."""

import importlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

NAN_INF_NEGATIVE = ["nan", "inf", "-1", "0"]


def _error_line(capsys, module: str, argv: list[str]) -> str:
    """Run `module`'s main(argv); assert the exit status 2 and a single error line, and return it."""
    main = importlib.import_module(module).main
    try:
        code = main([str(a) for a in argv])
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, (code, err)
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "Traceback" not in err, err
    return errors[0]


@pytest.fixture
def a_file(tmp_path) -> Path:
    path = tmp_path / "not_a_directory"
    path.write_text("a file\n")
    return path


@pytest.fixture
def read_only(tmp_path) -> Path:
    """A directory this process cannot write in: one made read-only or, for root (whom no mode
    stops), a directory of sysfs."""
    folder = tmp_path / "read_only"
    folder.mkdir()
    folder.chmod(0o555)
    for candidate in (folder, Path("/sys")):
        try:
            tempfile.TemporaryFile(dir=candidate).close()
        except OSError:
            yield candidate / "out"
            break
    else:
        pytest.skip("no directory here refuses this process a file")
    folder.chmod(0o755)


SWEEPS = ["benchmarks.kinematic_vs_dynamic", "benchmarks.n_links", "benchmarks.dmc_bridge"]


@pytest.mark.parametrize("module", SWEEPS)
@pytest.mark.parametrize("flag", ["--out", "--storage"])
def test_a_file_or_a_read_only_directory_for_the_cells_is_refused_by_name(module, flag, a_file, read_only, capsys):
    if module == "benchmarks.dmc_bridge":
        pytest.importorskip("dm_control")
    line = _error_line(capsys, module, [flag, a_file])
    assert f"{flag} {a_file}" in line and "is a file, not a directory; give a directory" in line
    line = _error_line(capsys, module, [flag, read_only])
    assert f"{flag} {read_only}" in line and "cannot write in" in line and "give a directory you can write to" in line
    assert not read_only.exists()
    line = _error_line(capsys, module, [flag, ""])
    assert f"{flag} is empty" in line


@pytest.mark.parametrize("module, argv, named", [
    ("benchmarks.kinematic_vs_dynamic", ["--seeds", "0"], "--seeds: 0 is not a positive whole number"),
    ("benchmarks.kinematic_vs_dynamic", ["--seeds", "-2"], "--seeds: -2 is not a positive whole number"),
    ("benchmarks.kinematic_vs_dynamic", ["--jobs", "0"], "--jobs: 0 is not a positive whole number"),
    ("benchmarks.kinematic_vs_dynamic", ["--modes", "bogus"], "--modes: invalid choice: 'bogus'"),
    ("benchmarks.kinematic_vs_dynamic", ["--models", "no_such_arm"], "no arm model 'no_such_arm'"),
    ("benchmarks.n_links", ["--reference-episodes", "-1"], "--reference-episodes: -1 is not a positive whole number"),
    ("benchmarks.n_links", ["--reference-episodes", "0"], "--reference-episodes: 0 is not a positive whole number"),
    ("benchmarks.n_links", ["--seeds", "0", "--reference-only"], "--seeds: 0 is not a positive whole number"),
    ("benchmarks.n_links", ["--links", "9"], "--links: invalid choice: 9"),
    ("benchmarks.n_links", ["--links", "2", "3", "2"], "--links 2 is given twice; give each value once"),
    ("benchmarks.kinematic_vs_dynamic", ["--modes", "torque", "torque"], "--modes torque is given twice"),
    ("benchmarks.kinematic_vs_dynamic", ["--models", "two_link", "two_link"], "--models two_link is given twice"),
    ("benchmarks.dmc_bridge", ["--tasks", "easy", "easy"], "--tasks easy is given twice"),
    ("benchmarks.dmc_bridge", ["--checkpoints", "5000", "5000"], "--checkpoints 5000 is given twice"),
    ("benchmarks.dmc_bridge", ["--tasks", "bogus"], "--tasks: invalid choice: 'bogus' (choose from 'easy', 'hard')"),
    ("benchmarks.dmc_bridge", ["--checkpoints", "0"], "--checkpoints: 0 is not a positive whole number"),
    ("benchmarks.dmc_bridge", ["--checkpoints", "5000", "-1"], "--checkpoints: -1 is not a positive whole number"),
    ("benchmarks.dmc_bridge", ["--seeds", "0"], "--seeds: 0 is not a positive whole number"),
    ("benchmarks.dmc_bridge", ["--eval-episodes", "0"], "--eval-episodes: 0 is not a positive whole number"),
    ("benchmarks.dmc_bridge", ["--save-every", "0"], "--save-every: 0 is not a positive whole number"),
    ("benchmarks.dmc_bridge", ["--jobs", "-1"], "--jobs: -1 is not a positive whole number"),
    ("benchmarks.dmc_bridge", ["--final-episodes", "-1"], "--final-episodes: -1 is not a whole number >= 0"),
    ("benchmarks.dmc_bridge", ["--gamma", "nan"], "--gamma nan is not a discount; give one in [0, 1)"),
    ("benchmarks.dmc_bridge", ["--gamma", "1"], "--gamma 1.0 is not a discount; give one in [0, 1)"),
    ("benchmarks.env_speed", ["--steps", "0"], "--steps: 0 is not a positive whole number"),
    ("benchmarks.env_speed", ["--steps", "-100"], "--steps: -100 is not a positive whole number"),
    ("benchmarks.env_speed", ["--repeats", "0"], "--repeats: 0 is not a positive whole number"),
    ("benchmarks.env_speed", ["--repeats", "-1"], "--repeats: -1 is not a positive whole number"),
    ("benchmarks.vector_speed", ["--repeats", "0"], "--repeats: 0 is not a positive whole number"),
    ("benchmarks.vector_speed", ["--quick", "--repeats", "-3"], "--repeats: -3 is not a positive whole number"),
    *[("benchmarks.vector_speed", ["--seconds", value], f"--seconds: {value} is not a positive number")
      for value in NAN_INF_NEGATIVE],
    ("benchmarks.train_speed", ["updates", "--repeats", "0"], "--repeats: 0 is not a positive whole number"),
    *[("benchmarks.train_speed", ["updates", "--seconds", value], f"--seconds: {value} is not a positive number")
      for value in NAN_INF_NEGATIVE],
    ("benchmarks.train_speed", ["threads", "--repeats", "-1"], "--repeats: -1 is not a positive whole number"),
    ("benchmarks.train_speed", ["batches", "--batch-sizes", "0"], "--batch-sizes: 0 is not a positive whole number"),
    ("benchmarks.train_speed", ["batches", "--model", "nope"], "no arm model 'nope'"),
    ("benchmarks.train_speed", ["batches", "--candidate", "U4"], "'U4' is not NAME=FLAGS"),
    ("benchmarks.train_speed", ["batches", "--candidate", "U4=--updates-per-step 0"],
     "--candidate U4: updates_per_step must be positive"),
    ("benchmarks.train_speed", ["time-to-success", "--eval-every", "0"],
     "--eval-every: 0 is not a positive whole number"),
    ("benchmarks.train_speed", ["time-to-success", "--budget", "-5"], "--budget: -5 is not a positive whole number"),
    ("benchmarks.train_speed", ["time-to-success", "--seeds", "0"], "--seeds: 0 is not a positive whole number"),
    ("benchmarks.train_speed", ["time-to-success", "--threshold", "0"], "--threshold: 0 is not a positive number"),
    ("benchmarks.train_speed", ["time-to-success", "--threshold", "1.5"], "--threshold 1.5 is not a success rate"),
    ("benchmarks.train_speed", ["all", "--seconds", "nan"], "--seconds: nan is not a positive number"),
    ("benchmarks.render_speed", ["--frames", "0"], "--frames: 0 is not a positive whole number"),
    ("benchmarks.render_speed", ["--width", "-320"], "--width: -320 is not a positive whole number"),
    ("benchmarks.probes.stuck_joints", ["--checkpoint", "run", "--episodes", "0"],
     "--episodes: 0 is not a positive whole number"),
    ("benchmarks.probes.stuck_joints", ["--checkpoint", "run", "--gammas", "1.0"], "--gammas must lie in [0, 1)"),
    ("benchmarks.probes.unreachable", ["--pointing", "--episodes", "-1"], "--episodes: -1 is not a positive whole number"),
    ("benchmarks.probes.unreachable", [], "give --checkpoint RUN_DIR ... and/or --pointing"),
    ("benchmarks.probes.joint_space_plan", ["--episodes", "0"], "--episodes: 0 is not a positive whole number"),
    ("benchmarks.probes.joint_space_plan", ["--model", "no_such_arm", "--episodes", "1"], "no arm model 'no_such_arm'"),
    ("benchmarks.probes.actor_polish", ["--checkpoint", "run", "--updates", "-1"],
     "--updates: -1 is not a whole number >= 0"),
])
def test_a_bad_count_or_duration_is_one_line_naming_it(module, argv, named, capsys):
    if module == "benchmarks.dmc_bridge":
        pytest.importorskip("dm_control")
    line = _error_line(capsys, module, argv)
    assert named in line, line


def _evaluation(**changes) -> dict:
    report = {"checkpoint": "runs/x", "model": "three_link", "mode": "torque", "goal_mode": "random", "episodes": 2,
              "success_rate": 0.5, "median_steps_to_success": 60.0, "mean_final_distance": 0.04, "reached_share": 0.5,
              "mean_exits_after_reach": 0.5, "failures_never_reached": 1, "failures_reached_not_held": 0,
              "failures_ended_at_joint_limit": 0, "episodes_detail": [{"success": True}, {"success": False}]}
    report.update(changes)
    return {k: v for k, v in report.items() if v is not ...}


@pytest.mark.parametrize("report, named", [
    (_evaluation(success_rate="high"), "success_rate is 'high', not a rate in [0, 1]"),
    (_evaluation(success_rate=1.5), "success_rate is 1.5, not a rate in [0, 1]"),
    (_evaluation(episodes="2"), "episodes is '2', not a positive whole number"),
    (_evaluation(episodes=0), "episodes is 0, not a positive whole number"),
    (_evaluation(model=3), "model is 3, not an arm's name"),
    (_evaluation(failures_never_reached=1.5), "failures_never_reached is 1.5, not a count"),
    (_evaluation(failures_reached_not_held=-1), "failures_reached_not_held is -1, not a count"),
    (_evaluation(median_steps_to_success="fast"), "median_steps_to_success is 'fast', not a step count or null"),
    (_evaluation(mean_final_distance=float("nan")), "mean_final_distance is nan, not a distance in metres"),
    (_evaluation(mode=...), "has no mode: it is not an evaluation"),
    (_evaluation(reached_share=...), "has no reached_share: it was written by an older arm_mj.evaluate"),
    ([1, 2], "has no model, mode, goal_mode, episodes"),
])
def test_a_hand_edited_evaluation_is_one_line_naming_the_field(tmp_path, capsys, report, named):
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(report))
    line = _error_line(capsys, "benchmarks.evaluations", [path])
    assert str(path) in line and named in line, line


@pytest.mark.parametrize("report, named", [
    (_evaluation(episodes_detail=...), "has no episodes_detail"),
    (_evaluation(episodes_detail=[{"success": "yes"}, {"success": False}]), "episodes_detail is"),
    (_evaluation(episodes_detail=[{"success": True}]), "episodes_detail lists 1 episodes, not the 2 of episodes"),
])
def test_a_hand_edited_evaluation_is_refused_by_the_probe_that_reads_its_episodes(tmp_path, capsys, report, named):
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(report))
    line = _error_line(capsys, "benchmarks.probes.failure_starts", [path])
    assert named in line and "arm_mj.evaluate --checkpoint RUN --out FILE" in line, line


def test_the_figure_path_is_checked_before_anything_is_read(tmp_path, read_only, capsys):
    path = tmp_path / "e.json"
    path.write_text(json.dumps(_evaluation()))
    line = _error_line(capsys, "benchmarks.evaluations", [path, "--figure", read_only / "n.png"])
    assert "cannot write in" in line and "give a directory you can write to" in line
    line = _error_line(capsys, "benchmarks.evaluations", [path, "--figure", tmp_path / "n.jpg"])
    assert "give a path ending in .png" in line


def test_n_links_reference_only_renders_nothing_and_minds_no_mujoco_gl(tmp_path):
    out = tmp_path / "refs"
    env = dict(os.environ, MUJOCO_GL="bogus", PYOPENGL_PLATFORM="bogus", OMP_NUM_THREADS="1")
    result = subprocess.run([sys.executable, "-m", "benchmarks.n_links", "--links", "2", "--modes", "kinematic",
                             "--reference-only", "--reference-episodes", "1", "--out", str(out)],
                            capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    assert "| 2 links kinematic | planned pose | 1 | 100.0% |" in result.stdout
    assert (out / "reference.csv").read_text().count("\n") == 3  # the header and both references


def test_time_to_success_without_stable_baselines3_says_so_before_training(capsys, monkeypatch):
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "stable_baselines3" else find_spec(name, *a))
    line = _error_line(capsys, "benchmarks.train_speed", ["time-to-success", "--budget", "100"])
    assert "Stable-Baselines3, which is not installed" in line and '.[bench]' in line


def test_dmc_bridge_renders_nothing_and_minds_no_mujoco_gl():
    env = dict(os.environ, MUJOCO_GL="bogus", PYOPENGL_PLATFORM="bogus", OMP_NUM_THREADS="1")
    result = subprocess.run([sys.executable, "-m", "benchmarks.dmc_bridge", "--tasks", "bogus"],
                            capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "--tasks: invalid choice: 'bogus'" in result.stderr.strip().splitlines()[-1]
