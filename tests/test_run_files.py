"""A run directory knows its files: fresh runs and other CLIs' outputs never write over them, a resume
refuses files of another run, every rewrite is atomic, and each refusal is one line, exit status 2,
with the run's files byte-identical.

Most cases call the CLIs' main() in this process (fast); a few need a fresh interpreter (a file size
limit, MUJOCO_GL read at import)."""

import csv
import json
import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from arm_mj import evaluate, generate, train, video
from arm_mj.run import checkpoint, plots
from arm_mj.run.loop import CsvLog, EPISODE_FIELDS
from arm_mj.run.rundir import check_not_run_file, run_directory, write_json, RunDirectoryError

TINY = ["--actor-hidden", "8", "--critic-hidden", "8", "--batch-size", "8", "--learning-starts", "50",
        "--eval-episodes", "1", "--no-progress"]


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _call(main, argv) -> int:
    try:
        return main([str(a) for a in argv])
    except SystemExit as stop:  # argparse's refusals
        return stop.code


def _refused(capsys, main, argv, *words) -> str:
    """Run a CLI's main in this process; assert exit status 2 and one `error:` line naming `words`."""
    capsys.readouterr()
    status = _call(main, argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert status == 2, (status, err)
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def _one_line_error(result, *words) -> None:
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A finished 2-link run of 650 steps on 3 arms: 651 steps, as the last batched step passes the budget."""
    out = tmp_path_factory.mktemp("runs") / "run"
    assert _call(train.main, ["--total-steps", 650, "--eval-every", 325, "--checkpoint-every", 50,
                              "--num-envs", 3, "--out", out, *TINY]) == 0
    assert torch.load(out / "checkpoint.pt", weights_only=True)["step"] == 651
    assert len(list(csv.DictReader((out / "episodes.csv").open()))) == 3  # one 200-step episode per arm
    return out


@pytest.fixture
def run(finished_run, tmp_path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy)
    return copy


def test_a_finished_run_whose_budget_is_no_multiple_of_the_arms_resumes(run, capsys):
    before = [r["step"] for r in csv.DictReader((run / "eval.csv").open())]
    assert _call(train.main, ["--resume", run, "--no-progress"]) == 0
    assert torch.load(run / "checkpoint.pt", weights_only=True)["step"] == 651
    assert [r["step"] for r in csv.DictReader((run / "eval.csv").open())] == before == ["327", "651"]
    # --resume also takes the run's checkpoint.pt, and uses its directory.
    assert _call(train.main, ["--resume", run / "checkpoint.pt", "--no-progress"]) == 0
    assert run_directory(run / "checkpoint.pt") == run


@pytest.mark.parametrize("name", ["eval.csv", "episodes.csv", "config.json", "summary.json", "figure5.png",
                                  "eval_success.png", "tb", "videos"])
def test_a_new_run_refuses_a_directory_holding_any_file_of_a_run(tmp_path, capsys, name):
    out = tmp_path / "old"
    out.mkdir()
    if name in ("tb", "videos"):
        (out / name).mkdir()
        (out / name / "kept").write_text("x")
    else:
        (out / name).write_text("kept")
    before = _snapshot(out)
    _refused(capsys, train.main, ["--total-steps", 50, "--out", out, *TINY], name, "no checkpoint.pt", "fresh --out")
    assert _snapshot(out) == before


def test_a_finished_run_whose_checkpoint_was_deleted_is_not_overwritten(run, capsys):
    (run / "checkpoint.pt").unlink()
    before = _snapshot(run)
    _refused(capsys, train.main, ["--total-steps", 650, "--num-envs", 3, "--out", run, *TINY],
             "eval.csv", "summary.json")
    assert _snapshot(run) == before


@pytest.mark.parametrize("edit, named", [
    ("config_mode", "mode 'torque' against 'kinematic'"),
    ("config_seed", "seed 7 against 0"),
    ("config_agent", "gamma"),
    ("episodes_row", "return"),
    ("eval_row", "success_rate"),
])
def test_a_resume_refuses_files_of_another_run_naming_the_difference(run, capsys, edit, named):
    config = json.loads((run / "config.json").read_text())
    if edit.startswith("config_"):
        if edit == "config_mode":
            config["identity"]["mode"] = config["run"]["mode"] = "torque"
        elif edit == "config_seed":
            config["identity"]["seed"] = config["run"]["seed"] = 7
        else:
            config["agent"]["gamma"] = 0.5
        (run / "config.json").write_text(json.dumps(config))
    else:
        name = "episodes.csv" if edit == "episodes_row" else "eval.csv"
        rows = list(csv.reader((run / name).open()))
        column = rows[0].index("return" if edit == "episodes_row" else "success_rate")
        rows[-1][column] = "0.123"
        with (run / name).open("w", newline="") as f:
            csv.writer(f).writerows(rows)
    before = _snapshot(run)
    _refused(capsys, train.main, ["--resume", run, "--total-steps", 900, "--no-progress"], named, "another run")
    assert _snapshot(run) == before


def test_resume_refuses_another_checkpoint_file_and_an_out_elsewhere(run, tmp_path, capsys):
    shutil.copy(run / "checkpoint.pt", run / "other.pt")
    before = _snapshot(run)
    _refused(capsys, train.main, ["--resume", run / "other.pt"], "other.pt", f"pass the run directory {run}")
    _refused(capsys, train.main, ["--resume", run, "--out", tmp_path / "elsewhere"], "in place", "--out")
    assert not (tmp_path / "elsewhere").exists()
    assert _snapshot(run) == before


@pytest.mark.parametrize("main, argv", [
    (train.main, ["--out", ""]),
    (train.main, ["--resume", ""]),
    (evaluate.main, ["--checkpoint", "x", "--out", ""]),
    (video.main, ["--policy", "zero", "--out", ""]),
    (generate.main, ["--links", "3", "--out", ""]),
])
def test_an_empty_path_is_refused(capsys, main, argv):
    _refused(capsys, main, argv, "is empty")


@pytest.mark.parametrize("target", ["checkpoint.pt", "eval.csv", "config.json", "tb/out.json"])
def test_evaluate_never_writes_over_a_run_s_own_files(run, capsys, target):
    before = _snapshot(run)
    _refused(capsys, evaluate.main, ["--checkpoint", run, "--episodes", 1, "--out", run / target],
             "would write over the run", "name another file")
    assert _snapshot(run) == before


def test_video_and_generate_never_write_over_a_run_s_own_files(run, capsys):
    before = _snapshot(run)
    _refused(capsys, video.main, ["--checkpoint", run, "--out", run / "videos" / "eval_00000327.mp4"],
             "would write over the run")
    with pytest.raises(RunDirectoryError, match="would write over the run"):
        check_not_run_file(run / "tb" / "arm.xml")
    assert _snapshot(run) == before


@pytest.mark.parametrize("device", ["mps", "meta"])
def test_an_unsupported_device_is_one_line_and_changes_nothing(run, capsys, device):
    before = _snapshot(run)
    _refused(capsys, train.main, ["--resume", run, "--device", device, "--no-progress"], f"device '{device}'",
             "--device cpu")
    assert _snapshot(run) == before


def test_chain_angles_are_no_option_of_the_learner(tmp_path, capsys):
    out = tmp_path / "chain"
    _refused(capsys, train.main, ["--chain-angles", 3, "--total-steps", 50, "--out", out, *TINY], "--chain-angles")
    assert not out.exists()


@pytest.mark.parametrize("damage, named", [
    ("extra_field", "does not know (colour)"),
    ("dmc_bridge", "dm_control bridge run"),
    ("no_run_config", "holds no run config"),
])
def test_a_checkpoint_the_loader_does_not_expect_is_one_line(run, capsys, damage, named):
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    if damage == "extra_field":
        state["run_config"]["colour"] = "red"
    elif damage == "dmc_bridge":
        state["run_config"] = {"task": "easy", "seed": 0, "checkpoints": [1000], "save_every": 500,
                               "eval_episodes": 10}
    else:
        del state["run_config"]
    checkpoint.save(state, run / "checkpoint.pt")
    before = _snapshot(run)
    _refused(capsys, evaluate.main, ["--checkpoint", run, "--episodes", 1, "--out", run.parent / "e.json"], named)
    _refused(capsys, train.main, ["--resume", run, "--no-progress"], named)
    _refused(capsys, video.main, ["--checkpoint", run, "--out", run.parent / "v.gif"], named)
    assert _snapshot(run) == before


def test_a_full_disk_while_checkpointing_is_one_line_and_keeps_the_checkpoint(run, capsys, monkeypatch):
    before = (run / "checkpoint.pt").read_bytes()

    def full(obj, f, *args, **kwargs):
        f.write(b"PK\x03\x04 partial")  # torch has begun the file when the disk fills
        raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 768 vs 662")

    monkeypatch.setattr(checkpoint.torch, "save", full)
    _refused(capsys, train.main, ["--resume", run, "--total-steps", 900, "--no-progress"],
             f"cannot write the checkpoint {run / 'checkpoint.pt'}", "full disk", "nothing was replaced")
    assert (run / "checkpoint.pt").read_bytes() == before
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]  # no temporary left behind


def _limited(limit_bytes: int):
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))


def test_a_real_file_size_limit_while_checkpointing_is_one_line(tmp_path):
    """The file system refuses the checkpoint (as a full disk would: Python ignores SIGXFSZ, so writes
    past the limit fail with EFBIG) and torch raises RuntimeError, reported as one line."""
    out = tmp_path / "full"
    # Networks large enough that torch's own zip writer hits the limit (a small file fails in Python's flush).
    result = subprocess.run([sys.executable, "-m", "arm_mj.train", "--total-steps", "50", "--num-envs", "1",
                             "--out", str(out), *TINY, "--actor-hidden", "256", "256"], capture_output=True, text=True,
                            timeout=300,
                            env=dict(os.environ, OMP_NUM_THREADS="1"), preexec_fn=_limited(12_000))
    _one_line_error(result, "cannot write the checkpoint", "nothing was replaced")
    assert not (out / "checkpoint.pt").exists()


def test_a_gif_on_a_full_disk_is_one_line_with_no_exit_time_traceback(tmp_path):
    # The rollout is replaced by synthetic frames: this is about the write, and rendering is slow.
    code = ("import sys, numpy as np\nfrom arm_mj import video\nfrom arm_mj.render import recording\n"
            "frames = [[np.random.default_rng(i).integers(0, 255, (240, 320, 3), dtype=np.uint8) for i in range(30)]]\n"
            "recording.rollout_frames = lambda *args, **kwargs: frames\n"
            "sys.exit(video.main(sys.argv[1:]))\n")
    out = tmp_path / "clip.gif"
    result = subprocess.run([sys.executable, "-c", code, "--policy", "zero", "--episodes", "1", "--out", str(out)],
                            capture_output=True, text=True, timeout=300, preexec_fn=_limited(60_000))
    result.stderr = "\n".join(line for line in result.stderr.splitlines() if not line.startswith("rendering:"))
    _one_line_error(result, f"cannot write {out}", "free space")
    assert "Exception ignored" not in result.stderr and not out.exists()
    assert not list(tmp_path.iterdir())  # no partial file left


@pytest.mark.parametrize("argv, named", [
    (["--fps", "0.001", "--out", "x.gif"], "at least 0.00153"),
    (["--width", "321", "--height", "241", "--out", "x.mp4"], "even width and height"),
    (["--height", "241", "--side-by-side", "torque", "--out", "x.mp4"], "640x241"),
])
def test_video_settings_a_file_cannot_hold_are_refused_before_rendering(tmp_path, capsys, monkeypatch, argv, named):
    monkeypatch.chdir(tmp_path)
    _refused(capsys, video.main, ["--policy", "zero", *argv], named)
    assert not list(tmp_path.iterdir())


def test_generate_ignores_a_mujoco_gl_it_never_uses(tmp_path):
    out = tmp_path / "arm.xml"
    result = subprocess.run([sys.executable, "-m", "arm_mj.generate", "--links", "3", "--out", str(out)],
                            capture_output=True, text=True, timeout=120, env=dict(os.environ, MUJOCO_GL="bogus"))
    assert result.returncode == 0, result.stderr
    assert out.is_file() and "3 links" in result.stdout


def _fail_midway(monkeypatch):
    """Make the next atomic write fail after its data is written, before the rename."""

    def refuse(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", refuse)


def test_the_resume_time_rewrite_of_a_csv_is_atomic(run, monkeypatch):
    path = run / "episodes.csv"
    before = path.read_bytes()
    _fail_midway(monkeypatch)
    with pytest.raises(OSError, match="No space left on device"):
        CsvLog(path, EPISODE_FIELDS, keep_until=100)  # would drop every row (all at step 600)
    assert path.read_bytes() == before
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]  # no temporary left behind
    monkeypatch.undo()
    assert CsvLog(path, EPISODE_FIELDS, keep_until=100).rows == []
    assert list(csv.DictReader(path.open())) == [] and path.read_text().startswith("episode,step,")


def test_json_and_figures_are_rewritten_atomically(run, monkeypatch):
    before = _snapshot(run)
    _fail_midway(monkeypatch)
    with pytest.raises(OSError, match="nothing was replaced"):
        write_json(run / "summary.json", {"replaced": True})
    with pytest.raises(OSError, match="nothing was replaced"):
        plots.plot_run(run)
    assert _snapshot(run) == before
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]


def test_a_figure_written_atomically_is_the_png_savefig_writes(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot(np.arange(5))
    fig.savefig(tmp_path / "direct.png", dpi=110)
    written = plots._save(fig, tmp_path / "atomic.png")
    assert written.read_bytes() == (tmp_path / "direct.png").read_bytes()
