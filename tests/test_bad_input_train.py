"""Bad input to the training and evaluation CLIs, one test per class: each asserts the exit
status, that the message is one line naming the problem, and that nothing on disk changed
that should not have."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from arm_mj.env.models import assets_dir

TINY = ["--actor-hidden", "8", "--critic-hidden", "8", "--batch-size", "8", "--learning-starts", "50",
        "--eval-episodes", "1", "--no-progress", "--num-envs", "1"]


def _cli(module, *args, cwd=None, env=None, timeout=300):
    env = dict(os.environ if env is None else env, OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=timeout)


def _one_line_error(result, *words):
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ") and "Traceback" not in result.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def user_model_run(tmp_path_factory):
    """A 100-step run of a user's own arm file, given by a path relative to the working directory."""
    work = tmp_path_factory.mktemp("work")
    for name in ("two_link.xml", "common.xml", "scene.xml"):
        shutil.copy(assets_dir() / name, work / name)
    (work / "two_link.xml").rename(work / "my_arm.xml")
    result = _cli("arm_mj.train", "--model", "my_arm.xml", "--mode", "kinematic", "--total-steps", "100",
                  "--eval-every", "100", "--out", "run", *TINY, cwd=work)
    assert result.returncode == 0, result.stderr
    return work


@pytest.mark.parametrize("flags, named", [
    (["--total-steps", "0"], "total_steps"),
    (["--total-steps", "-5"], "total_steps"),
    (["--total-steps", "1.5"], "--total-steps"),
    (["--batch-size", "0"], "batch_size"),
    (["--buffer-size", "0"], "buffer_size"),
    (["--checkpoint-every", "0"], "checkpoint_every"),
    (["--seed", "-1"], "seed"),
    (["--tau", "5"], "tau"),
    (["--gamma", "1.5"], "gamma"),
    (["--actor-hidden", "0"], "actor_hidden"),
    (["--eval-every", "-100"], "eval_every"),
    (["--eval-every", "0"], "eval_every"),
    (["--eval-episodes", "0"], "eval_episodes"),
    (["--mode", "bogus"], "mode"),
    (["--goal-mode", "nowhere"], "goal_mode"),
    (["--control-dt", "nan"], "control_dt"),
    (["--model", "no_such_arm"], "no arm model"),
    (["--noise", "pink"], "noise"),
])
def test_train_refuses_bad_numbers_and_names_at_parse_time(tmp_path, flags, named):
    out = tmp_path / "run"
    # The bad flag comes last, where argparse lets it win; a refusal missed would train only 100 steps.
    result = _cli("arm_mj.train", "--total-steps", "100", *TINY, "--out", out, *flags)
    _one_line_error(result, named)
    assert not out.exists()  # refused before anything was written


@pytest.mark.parametrize("argv, status", [(["--help"], 0), (["--tau", "5"], 2), (["--model", "no_such_arm"], 2),
                                          (["--total-steps", "1.5"], 2)])
def test_help_and_a_refusal_come_before_torch_is_imported(argv, status, tmp_path):
    # torch takes seconds to import: --help and a bad flag or model answer without it.
    code = ("import sys\nfrom arm_mj.train import main\ntry:\n    status = main(sys.argv[1:])\n"
            "except SystemExit as stop:\n    status = stop.code\nprint(status, 'torch' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code, *argv, "--out", str(tmp_path / "run")],
                            capture_output=True, text=True, timeout=120)
    assert result.stdout.splitlines()[-1] == f"{status} False", (result.stdout, result.stderr)


def test_repeating_a_command_refuses_to_overwrite_the_run(user_model_run):
    run = user_model_run / "run"
    before = _snapshot(run)
    again = _cli("arm_mj.train", "--model", "my_arm.xml", "--mode", "kinematic", "--total-steps", "100",
                 "--eval-every", "100", "--out", "run", *TINY, cwd=user_model_run)
    _one_line_error(again, "already holds a run", "--resume", "--out")
    assert _snapshot(run) == before


def test_a_second_process_cannot_train_into_a_run_in_use(tmp_path):
    out = tmp_path / "busy"
    first = subprocess.Popen([sys.executable, "-m", "arm_mj.train", "--total-steps", "100000", "--out", str(out), *TINY],
                             env=dict(os.environ, OMP_NUM_THREADS="1"), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while not (out / ".lock").exists() and time.time() < deadline:
            time.sleep(0.05)
        second = _cli("arm_mj.train", "--total-steps", "3000", "--out", out, *TINY)
        if first.poll() is not None:
            pytest.skip("the first run ended before the second started")
        _one_line_error(second, "in use by another training process", f"pid {first.pid}")
    finally:
        first.kill()
        first.wait()
    # The kernel dropped the dead process's lock: the directory can be used again (here: resumed or refused
    # for having no checkpoint, but not reported as in use).
    third = _cli("arm_mj.train", "--total-steps", "100", "--eval-every", "100", "--out", out, *TINY)
    assert "in use" not in third.stderr


def test_resume_takes_the_device_and_cadence_flags(user_model_run, tmp_path):
    run = tmp_path / "moved"
    shutil.copytree(user_model_run / "run", run)  # resumed from another directory and working directory
    path = run / "checkpoint.pt"
    state = torch.load(path, weights_only=True)
    state["run_config"]["device"] = "cuda"  # as if trained on a GPU machine
    torch.save(state, path)
    result = _cli("arm_mj.train", "--resume", run, "--device", "cpu", "--total-steps", "200", "--eval-every", "50",
                  "--no-progress", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    config = json.loads((run / "config.json").read_text())["run"]
    assert config["device"] == "cpu" and config["total_steps"] == 200 and config["eval_every"] == 50
    steps = [line.split(",")[0] for line in (run / "eval.csv").read_text().splitlines()[1:]]
    assert steps == ["100", "150", "200"]


def test_resume_refuses_a_cuda_run_on_a_machine_without_cuda(user_model_run, tmp_path):
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    run = tmp_path / "gpu_run"
    shutil.copytree(user_model_run / "run", run)
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    state["run_config"]["device"] = "cuda"
    torch.save(state, run / "checkpoint.pt")
    before = _snapshot(run)
    _one_line_error(_cli("arm_mj.train", "--resume", run, "--total-steps", "200", "--no-progress"), "--device cpu")
    assert _snapshot(run) == before


def test_an_edited_model_file_is_refused_by_evaluate_and_resume(user_model_run, tmp_path):
    work = tmp_path / "edited"
    shutil.copytree(user_model_run, work)
    run = work / "run"
    # Same joints and sites, a longer first link: the observation size is unchanged.
    arm = (work / "my_arm.xml").read_text()
    assert 'pos="0.1 0 0"' in arm
    (work / "my_arm.xml").write_text(arm.replace('pos="0.1 0 0"', 'pos="0.12 0 0"', 1))
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    state["run_config"]["model"] = str(work / "my_arm.xml")
    torch.save(state, run / "checkpoint.pt")
    before = _snapshot(run)
    _one_line_error(_cli("arm_mj.evaluate", "--checkpoint", run, "--episodes", "1"), "another model", "fingerprint")
    _one_line_error(_cli("arm_mj.train", "--resume", run, "--total-steps", "200", "--no-progress"), "another model")
    assert _snapshot(run) == before


def test_a_relative_model_path_is_remembered_resolved(user_model_run, tmp_path):
    # From another working directory the run still finds the user's arm it was trained on.
    result = _cli("arm_mj.evaluate", "--checkpoint", user_model_run / "run", "--episodes", "1",
                  "--out", tmp_path / "e.json", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    config = json.loads((user_model_run / "run" / "config.json").read_text())["run"]
    assert config["model"] == str((user_model_run / "my_arm.xml").resolve())


@pytest.mark.parametrize("problem", ["directory", "read-only"])
def test_evaluate_prints_its_results_before_a_failing_write(user_model_run, tmp_path, problem):
    if problem == "directory":
        out = tmp_path / "a_dir"
        out.mkdir()
        words = ["directory"]
    else:
        if os.geteuid() == 0:
            out = Path("/proc/version_is_not_writable.json")  # root ignores file modes; /proc refuses writes
        else:
            locked = tmp_path / "locked"
            locked.mkdir()
            locked.chmod(0o500)
            out = locked / "e.json"
        words = ["cannot write", "printed above"]
    result = _cli("arm_mj.evaluate", "--checkpoint", user_model_run / "run", "--episodes", "1", "--out", out)
    _one_line_error(result, *words)
    if problem == "read-only":
        assert json.loads(result.stdout)["episodes"] == 1  # the evaluation itself was kept


@pytest.mark.parametrize("args, named", [
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "x"], "--episodes"),
])
def test_evaluate_refuses_bad_numbers(user_model_run, args, named):
    _one_line_error(_cli("arm_mj.evaluate", "--checkpoint", user_model_run / "run", *args), named)


@pytest.mark.parametrize("damage, named", [
    ("truncate", "truncated or corrupt"),
    ("missing", "no checkpoint at"),
    ("foreign", "not an arm_mj checkpoint"),
])
def test_a_bad_checkpoint_is_one_line_for_every_cli(user_model_run, tmp_path, damage, named):
    run = tmp_path / "damaged"
    shutil.copytree(user_model_run / "run", run)
    path = run / "checkpoint.pt"
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[:1000])
    elif damage == "missing":
        path.unlink()
    else:
        torch.save({"weights": torch.zeros(2)}, path)
    before = _snapshot(run)
    _one_line_error(_cli("arm_mj.evaluate", "--checkpoint", run, "--episodes", "1"), named)
    _one_line_error(_cli("arm_mj.train", "--resume", run, "--no-progress"), named)
    assert _snapshot(run) == before


def test_a_torn_last_csv_row_does_not_block_resume(user_model_run, tmp_path):
    run = tmp_path / "torn"
    shutil.copytree(user_model_run / "run", run)
    with (run / "eval.csv").open("a") as f:
        f.write("150,0.5,")  # a kill in the middle of an append
    result = _cli("arm_mj.train", "--resume", run, "--total-steps", "200", "--no-progress")
    assert result.returncode == 0, result.stderr
    steps = [line.split(",")[0] for line in (run / "eval.csv").read_text().splitlines()[1:]]
    assert steps == ["100", "200"]  # the torn row is gone, nothing else lost


def test_train_and_evaluate_ignore_a_bad_mujoco_gl_they_never_use(user_model_run, tmp_path):
    env = dict(os.environ, MUJOCO_GL="bogus")
    result = _cli("arm_mj.evaluate", "--checkpoint", user_model_run / "run", "--episodes", "1",
                  "--out", tmp_path / "e.json", env=env)
    assert result.returncode == 0, result.stderr
    result = _cli("arm_mj.train", "--total-steps", "60", "--eval-every", "60", "--out", tmp_path / "t", *TINY, env=env)
    assert result.returncode == 0, result.stderr


def test_no_warning_that_is_not_about_the_run(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
    result = _cli("arm_mj.train", "--total-steps", "60", "--eval-every", "60", "--out", tmp_path / "t", *TINY, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stderr.strip() == ""


def test_an_optional_bool_field_takes_a_flag_and_its_no_form():
    """DDPGConfig.bf16 is bool | None: --bf16 / --no-bf16 set it, leaving it out leaves it to the
    device, and a value after the flag is refused rather than read as True ("--bf16 false" did)."""
    from agents import DDPGConfig
    from arm_mj.train import _overrides, build_parser

    parser = build_parser()
    assert _overrides(parser.parse_args(["--bf16"]), DDPGConfig)["bf16"] is True
    assert _overrides(parser.parse_args(["--no-bf16"]), DDPGConfig)["bf16"] is False
    assert "bf16" not in _overrides(parser.parse_args([]), DDPGConfig)
    with pytest.raises(SystemExit):
        parser.parse_args(["--bf16", "false"])
