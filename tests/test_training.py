"""The training CLI end to end on tiny budgets: files, exact resume after kill -9, bad checkpoints."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from arm_mj.run import checkpoint
from arm_mj.run.checkpoint import CheckpointError

TINY = [
    "--actor-hidden", "32", "32", "--critic-hidden", "32", "32", "--batch-size", "32",
    "--learning-starts", "100", "--eval-episodes", "2", "--no-progress", "--num-envs", "1",
]


def _train(args, **kwargs):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "arm_mj.train", *args], env=env, capture_output=True, text=True, **kwargs)


def _rows(path: Path):
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "smoke"
    result = _train(["--model", "two_link", "--mode", "torque", "--total-steps", "200", "--eval-every", "100",
                     "--checkpoint-every", "100", "--out", str(out), *TINY], timeout=300)
    assert result.returncode == 0, result.stderr
    return out, result


def test_a_200_step_run_writes_checkpoint_metrics_and_plots(smoke_run):
    out, result = smoke_run
    for name in ("checkpoint.pt", "episodes.csv", "eval.csv", "summary.json", "config.json", "figure5.png", "eval_success.png"):
        assert (out / name).is_file(), name
    assert any(p.name.startswith("events.out.tfevents") for p in (out / "tb").iterdir())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["total_steps"] == 200 and summary["mode"] == "torque"
    assert [int(r["step"]) for r in _rows(out / "eval.csv")] == [100, 200]
    assert int(_rows(out / "episodes.csv")[0]["length"]) == 200  # a 2-link episode truncates at 200
    state = torch.load(out / "checkpoint.pt", weights_only=True)
    assert state["format"] == checkpoint.FORMAT and state["step"] == 200
    assert "gamma = 0.9 " in result.stdout  # the hyperparameters are printed at start
    assert "wrote" in result.stdout


def test_evaluate_cli_reports_the_held_out_success(smoke_run, tmp_path):
    out, _ = smoke_run
    target = tmp_path / "e.json"
    result = subprocess.run([sys.executable, "-m", "arm_mj.evaluate", "--checkpoint", str(out), "--episodes", "3",
                             "--out", str(target)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(target.read_text())
    assert report["episodes"] == 3 and 0.0 <= report["success_rate"] <= 1.0
    assert len(report["episodes_detail"]) == 3


@pytest.mark.parametrize("num_envs,options", [("1", []), ("16", []), ("16", ["--her-fraction", "0.5", "--random-repeat", "2"]),
                                              ("16", ["--noise", "ou"])])
def test_resume_after_kill_9_continues_exactly(tmp_path, num_envs, options):
    common = ["--model", "two_link", "--mode", "kinematic", "--total-steps", "800", "--eval-every", "400",
              "--checkpoint-every", "200", *TINY, "--num-envs", num_envs, *options]
    whole = tmp_path / "whole"
    assert _train([*common, "--out", str(whole)], timeout=300).returncode == 0

    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "arm_mj.train", *common, "--out", str(killed)],
                            env=dict(os.environ, OMP_NUM_THREADS="1"), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while not (killed / "checkpoint.pt").exists() and time.time() < deadline:
        time.sleep(0.02)
    still_running = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert still_running, "the run finished before it could be killed"
    assert not (killed / "summary.json").exists()

    resumed = _train(["--resume", str(killed), "--no-progress"], timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert _rows(killed / "episodes.csv") == _rows(whole / "episodes.csv")
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]  # noqa: E731
    assert strip(_rows(killed / "eval.csv")) == strip(_rows(whole / "eval.csv"))
    a = torch.load(whole / "checkpoint.pt", weights_only=True)["agent"]["actor"]
    b = torch.load(killed / "checkpoint.pt", weights_only=True)["agent"]["actor"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resume_with_a_larger_budget_extends_the_run(smoke_run, tmp_path):
    import shutil

    src, _ = smoke_run
    run = tmp_path / "extended"
    shutil.copytree(src, run)
    result = _train(["--resume", str(run), "--total-steps", "400", "--no-progress"], timeout=300)
    assert result.returncode == 0, result.stderr
    assert torch.load(run / "checkpoint.pt", weights_only=True)["step"] == 400
    assert [int(r["step"]) for r in _rows(run / "eval.csv")] == [100, 200, 300, 400]
    assert [int(r["step"]) for r in _rows(run / "episodes.csv")] == [200, 400]  # 200-step episodes, none lost


def test_the_cli_summary_and_checkpoint_say_which_precision_the_updates_ran_in(smoke_run):
    from agents.ddpg import bf16_is_fast

    out, result = smoke_run
    here = bf16_is_fast(torch.device("cpu"))
    assert json.loads((out / "summary.json").read_text())["bf16"] is here
    line = next(line for line in result.stdout.splitlines() if line.startswith("updates in"))
    assert line.startswith(f"updates in {'bf16' if here else 'fp32'} on cpu")
    assert ("no bf16 matrix units" in line) is not here  # why a CPU without them trains slower
    assert torch.load(out / "checkpoint.pt", weights_only=True)["bf16"] is here


def test_a_resume_in_another_precision_says_its_curve_leaves_the_uninterrupted_one(smoke_run, tmp_path):
    import shutil

    run = tmp_path / "elsewhere"
    shutil.copytree(smoke_run[0], run)
    # As if trained on a machine that chose the other precision (bf16 on AMX, fp32 without).
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    here = state["bf16"]
    state["bf16"] = not here
    checkpoint.save(state, run / "checkpoint.pt")
    result = _train(["--resume", str(run), "--total-steps", "300", "--no-progress"], timeout=300)
    assert result.returncode == 0, result.stderr
    trained, now = ("fp32", "bf16") if here else ("bf16", "fp32")
    assert f"trained its updates in {trained} and resumes them in {now}" in result.stderr
    assert "from step 200" in result.stderr
    assert json.loads((run / "summary.json").read_text())["bf16"] is here

    same = _train(["--resume", str(run), "--total-steps", "400", "--no-progress"], timeout=300)
    assert same.returncode == 0 and "resumes them in" not in same.stderr


def test_the_summary_and_checkpoint_say_which_machine_computed_the_run(smoke_run):
    import mujoco
    import numpy as np

    from arm_mj.run.machine import cpu_model

    out, _ = smoke_run
    recorded = json.loads((out / "summary.json").read_text())["machine"]
    assert recorded == {"device": "cpu", "cpu": cpu_model(), "cpu_capability": torch.backends.cpu.get_cpu_capability(),
                        "torch": torch.__version__, "numpy": np.__version__,
                        "mujoco": mujoco.__version__,
                        **{k.lower(): os.environ[k] for k in ("MKL_CBWR", "MKL_ENABLE_INSTRUCTIONS") if os.environ.get(k)}}
    assert recorded["cpu"]  # a name, not an empty string
    assert torch.load(out / "checkpoint.pt", weights_only=True)["machine"] == recorded


def test_a_resume_on_another_machine_says_its_curve_can_leave_the_uninterrupted_one(smoke_run, tmp_path):
    import shutil

    run = tmp_path / "moved"
    shutil.copytree(smoke_run[0], run)
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    here = dict(state["machine"])
    state["machine"] = {**here, "cpu": "Some Other CPU", "cpu_capability": "AVX2" if here["cpu_capability"] != "AVX2" else "AVX512"}
    checkpoint.save(state, run / "checkpoint.pt")
    result = _train(["--resume", str(run), "--total-steps", "300", "--no-progress"], timeout=300)
    assert result.returncode == 0, result.stderr
    note = next(line for line in result.stderr.splitlines() if "another machine" in line)
    assert f"cpu Some Other CPU -> {here['cpu']}" in note and "cpu_capability" in note
    assert "torch" not in note.split("(")[1].split(")")[0]  # only the fields that differ are named
    assert "from step 200" in note
    # The run now records where it went on, so resuming it here again says nothing.
    assert torch.load(run / "checkpoint.pt", weights_only=True)["machine"] == here
    same = _train(["--resume", str(run), "--total-steps", "400", "--no-progress"], timeout=300)
    assert same.returncode == 0 and "another machine" not in same.stderr


def test_resume_refuses_to_change_what_defines_the_run(smoke_run):
    out, _ = smoke_run
    before = (out / "checkpoint.pt").read_bytes()
    for flags, named in ((["--mode", "kinematic"], "mode"), (["--gamma", "0.5"], "gamma"),
                         (["--curled-starts", "0.5"], "curled_starts"),
                         (["--total-steps", "100"], "already trained 200")):
        result = _train(["--resume", str(out), *flags, "--no-progress"], timeout=300)
        assert result.returncode != 0
        assert named in result.stderr
    assert (out / "checkpoint.pt").read_bytes() == before


def test_truncated_checkpoint_gives_a_clear_error(smoke_run, tmp_path):
    out, _ = smoke_run
    data = (out / "checkpoint.pt").read_bytes()
    broken = tmp_path / "checkpoint.pt"
    broken.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        checkpoint.load(broken)
    result = subprocess.run([sys.executable, "-m", "arm_mj.evaluate", "--checkpoint", str(broken)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and "truncated or corrupt" in result.stderr


def test_foreign_and_missing_checkpoints_give_clear_errors(tmp_path):
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="not an arm_mj checkpoint"):
        checkpoint.load(foreign)
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        checkpoint.load(tmp_path / "nothing_here")


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.pt"
    checkpoint.save({"step": 1}, path)

    def explode(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", explode)
    with pytest.raises(OSError, match="disk full"):
        checkpoint.save({"step": 2}, path)
    assert checkpoint.load(path)["step"] == 1  # the old checkpoint survives whole
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]  # no temporary left behind


def test_train_video_flag_writes_a_clip_at_each_evaluation(tmp_path):
    out = tmp_path / "video_run"
    result = _train(["--model", "two_link", "--mode", "kinematic", "--total-steps", "100", "--eval-every", "50",
                     "--video", "--out", str(out), *TINY], timeout=300)
    assert result.returncode == 0, result.stderr
    clips = sorted((out / "videos").glob("*.mp4"))
    assert [c.name for c in clips] == ["eval_00000050.mp4", "eval_00000100.mp4"]
    import imageio.v3 as iio

    assert iio.imread(clips[0]).shape[1:] == (240, 320, 3)


def test_sweep_cells_train_the_plain_command_s_agent():
    from arm_mj.run.config import default_agent_config
    from benchmarks.sweep import Cell

    assert Cell("four_link", "torque", 0).agent_config() == default_agent_config()
    assert Cell("four_link", "torque", 0, agent=(("gamma", 0.8),)).agent_config() == default_agent_config(gamma=0.8)


@pytest.mark.parametrize("extra, expected", [((), 8), (("--search-candidates", "0"), 0)])
def test_train_cli_applies_the_default_under_the_user_s_flag(tmp_path, extra, expected):
    out = tmp_path / "run"
    result = _train(["--model", "three_link", "--mode", "torque", "--total-steps", "50", "--eval-every", "50",
                     "--out", str(out), *TINY, *extra], timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads((out / "config.json").read_text())["agent"]["search_candidates"] == expected


@pytest.mark.parametrize("extra, expected", [((), 1e-4), (("--actor-lr-final", "0.0005"), 5e-4)])
def test_train_cli_applies_the_mode_default_under_the_user_s_flag(tmp_path, extra, expected):
    out = tmp_path / "run"
    result = _train(["--model", "two_link", "--mode", "kinematic", "--total-steps", "50", "--eval-every", "50",
                     "--out", str(out), *TINY, *extra], timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads((out / "config.json").read_text())["agent"]["actor_lr_final"] == expected


def test_the_seed_faithful_row_keeps_the_learning_rates_of_the_seeds():
    from arm_mj.run.config import default_agent_config
    from benchmarks.kinematic_vs_dynamic import cells_for

    cells = cells_for(["two_link"], ["kinematic"], seeds=1, quick=False, tutorial_row=True)
    faithful = next(c for c in cells if c.label.startswith("tutorial-faithful"))
    ours = next(c for c in cells if c.label.startswith("ours"))
    faithful_cfg = faithful.agent_config()
    assert faithful_cfg.actor_lr == faithful_cfg.critic_lr == 1e-3
    assert faithful_cfg.actor_lr_final is None and faithful_cfg.random_eps == 0.0
    assert ours.agent_config() == default_agent_config()


def test_the_default_evaluation_interval_is_a_tenth_of_the_budget_but_not_below_the_floor():
    from arm_mj.run.config import MIN_EVAL_EVERY, TrainConfig

    assert TrainConfig(model="three_link", mode="kinematic").resolved().eval_every == 10_000  # 100k budget: a tenth
    assert TrainConfig(model="four_link", mode="torque").resolved().eval_every == 15_000  # 150k: a tenth
    assert TrainConfig(model="two_link", mode="torque", total_steps=40_000).resolved().eval_every == 5_000  # the floor
    assert TrainConfig(model="two_link", mode="torque", total_steps=3_000).resolved().eval_every == MIN_EVAL_EVERY
    assert TrainConfig(model="two_link", mode="torque", total_steps=3_000, eval_every=300).resolved().eval_every == 300


def test_the_ablation_rows_add_one_fix_each_and_all_fixes_together_are_our_defaults():
    import dataclasses

    from arm_mj.run.config import default_agent_config
    from benchmarks.kinematic_vs_dynamic import FIXES, TUTORIAL_SETUP, _with_fix, cells_for

    cells = cells_for(["two_link"], ["kinematic"], seeds=2, quick=False, tutorial_row=True, ablation=True)
    faithful = dataclasses.asdict(next(c for c in cells if c.label.startswith("tutorial-faithful two_link")).agent_config())
    for fix, fields in FIXES:
        rows = [c for c in cells if c.label == f"tutorial-faithful {fix}"]
        assert [c.seed for c in rows] == [0, 1] and all(c.goal_mode == "square" for c in rows)
        changed = {k for k, v in dataclasses.asdict(rows[0].agent_config()).items() if faithful[k] != v}
        assert changed == set(fields), fix
    everything = TUTORIAL_SETUP
    for _, fields in FIXES:
        everything = _with_fix(everything, fields)
    from agents import DDPGConfig

    assert DDPGConfig(**dict(everything)) == default_agent_config()


def test_quick_mode_lets_the_seed_faithful_row_and_its_ablation_rows_learn_within_the_budget():
    from benchmarks.kinematic_vs_dynamic import cells_for

    cells = cells_for(["two_link"], ["kinematic"], seeds=1, quick=True, tutorial_row=True, ablation=True)
    faithful = [c for c in cells if c.label.startswith("tutorial-faithful")]
    assert len(faithful) == 10  # the row and its nine ablation rows
    for cell in faithful:
        cfg = cell.agent_config()
        assert cfg.learning_starts == 1000 < cell.total_steps and cfg.buffer_size == 1000, cell.label
