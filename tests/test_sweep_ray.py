"""The sweep's Ray back-end on a Ray of 2 CPUs on this machine: the cells and files of the
local back-end, failures reported alike, a killed worker retried from its checkpoint, and
one-line errors for a missing Ray or an address where none answers."""

import argparse
import csv
import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest
import torch

from benchmarks.sweep import (
    BackendError,
    Cell,
    train_cell,
    add_backend_arguments,
    check_backend_arguments,
    run_cells,
    run_cells_from_args,
)
from benchmarks.sweep.ray_backend import INSTALL

TINY_AGENT = (("actor_hidden", (16,)), ("critic_hidden", (16,)), ("batch_size", 16), ("learning_starts", 50))
CELLS = [Cell("two_link", "kinematic", seed, total_steps=400, agent=TINY_AGENT, eval_episodes=2) for seed in (0, 1)]
BROKEN = Cell("no_such_arm", "kinematic", 0, total_steps=400, agent=TINY_AGENT, eval_episodes=2)
# One arm, 200-step episodes: the first checkpoint is written at step 200, half-way.
HALVES = Cell("two_link", "kinematic", 0, total_steps=400, agent=TINY_AGENT, eval_episodes=2, num_envs=1,
              checkpoint_every=200)


def _import_ray():
    if os.environ.get("CI"):
        import ray  # CI installs the ray extra: without it these tests fail rather than skip

        return ray
    return pytest.importorskip("ray", reason=f"the Ray back-end's tests need Ray: {INSTALL}")


@pytest.fixture(scope="module")
def ray_session():
    """One Ray for the module's tests (it takes seconds to start), on loopback only."""
    with pytest.MonkeyPatch.context() as env:
        env.setenv("RAY_USAGE_STATS_ENABLED", "0")
        # The switch Ray uses for a one-machine Ray on macOS: its node address is 127.0.0.1,
        # so nothing beyond this machine is reached.
        env.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        ray = _import_ray()
        # The test process's own tests/ folder, where the worker below lives, is not on the workers' path.
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
        try:
            yield ray
        finally:
            ray.shutdown()


def _rows(path: Path, drop=("wall_time_s",)) -> list[dict]:
    with path.open() as f:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(f)]


def _same_run(a: Path, b: Path) -> None:
    """Two cell directories hold the same training, wall times aside (training on the CPU is exact per seed)."""
    assert _rows(a / "episodes.csv") == _rows(b / "episodes.csv")
    assert _rows(a / "eval.csv") == _rows(b / "eval.csv")
    first = torch.load(a / "checkpoint.pt", weights_only=True)["agent"]["actor"]
    second = torch.load(b / "checkpoint.pt", weights_only=True)["agent"]["actor"]
    assert all(torch.equal(first[k], second[k]) for k in first)


def _as_written(summaries: list[dict]) -> list[dict]:
    """As summary.json holds them: tuples become lists."""
    return json.loads(json.dumps(summaries))


def _final(summary: dict) -> dict:
    return {k: v for k, v in summary["final_eval"].items() if k != "wall_time_s"}


def test_ray_runs_the_cells_as_the_local_back_end_does(ray_session, tmp_path, capsys):
    cells = [CELLS[0], BROKEN, CELLS[1]]
    on_ray = run_cells(cells, tmp_path / "ray", backend="ray")
    local = run_cells(cells, tmp_path / "local", jobs=1)  # in this process: the pool's own test is in test_sweep
    assert on_ray.cells == local.cells == CELLS
    for ours, theirs in zip(on_ray.summaries, local.summaries):
        assert _final(ours) == _final(theirs) and ours["total_steps"] == theirs["total_steps"] == 400
    for cell in CELLS:
        _same_run(tmp_path / "ray" / cell.name, tmp_path / "local" / cell.name)
    # A failed cell is reported the same way by both, and stops neither.
    assert [c for c, _ in on_ray.failures] == [c for c, _ in local.failures] == [BROKEN]
    assert on_ray.failures[0][1] == local.failures[0][1] and "no_such_arm" in on_ray.failures[0][1]
    err = capsys.readouterr().err
    assert err.count(f"failed: {BROKEN.name}: ") == 2 and "running" in err and "failed 1" in err

    # Resume across back-ends: cells either finished are read back, by the other, not trained again.
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.glob("*/*/summary.json")}
    again = run_cells(CELLS, tmp_path / "ray", jobs=2)
    assert again.summaries == _as_written(on_ray.summaries)
    assert run_cells(CELLS, tmp_path / "local", backend="ray").summaries == _as_written(local.summaries)
    assert {p: p.stat().st_mtime_ns for p in tmp_path.glob("*/*/summary.json")} == stamps


def _killed_after_first_checkpoint(item):
    """The default worker, but its first attempt dies by SIGKILL, as the OOM killer would kill
    it, right after the cell's first checkpoint; each attempt notes its pid and the step of
    the checkpoint it found."""
    from arm_mj.run import checkpoint

    cell, directory = item
    found = Path(directory) / cell.name / "checkpoint.pt"
    attempts = Path(directory) / "attempts.txt"
    first = not attempts.exists()
    step = torch.load(found, weights_only=True)["step"] if found.exists() else None
    with attempts.open("a") as f:
        f.write(f"{os.getpid()} {step}\n")
    if first:
        save = checkpoint.save

        def save_then_die(state, path):
            save(state, path)
            os.kill(os.getpid(), signal.SIGKILL)

        checkpoint.save = save_then_die
    return train_cell(item)


def test_a_killed_cell_is_retried_and_resumes_from_its_checkpoint(ray_session, tmp_path):
    result = run_cells([HALVES], tmp_path / "ray", backend="ray", worker=_killed_after_first_checkpoint)
    assert result.failures == [] and result.summaries[0]["total_steps"] == 400
    attempts = [line.split() for line in (tmp_path / "ray" / "attempts.txt").read_text().splitlines()]
    assert [step for _, step in attempts] == ["None", "200"]  # the retry found the half-way checkpoint
    assert attempts[0][0] != attempts[1][0]  # in a new process
    whole = run_cells([HALVES], tmp_path / "whole", jobs=1)
    assert _final(result.summaries[0]) == _final(whole.summaries[0])
    _same_run(tmp_path / "ray" / HALVES.name, tmp_path / "whole" / HALVES.name)


def test_an_address_where_no_ray_answers_is_a_clear_error_in_seconds(tmp_path, capsys):
    from benchmarks.kinematic_vs_dynamic import main

    _import_ray()
    started = time.perf_counter()
    with pytest.raises(BackendError, match=r"^no Ray cluster answers at 127\.0\.0\.1:1 \(.*\); .*ray start --head"):
        run_cells(CELLS, tmp_path / "sweep", backend="ray", address="127.0.0.1:1")
    with pytest.raises(SystemExit) as stop:
        main(["--quick", "--models", "two_link", "--modes", "kinematic", "--seeds", "1", "--no-tutorial-row",
              "--backend", "ray", "--address", "127.0.0.1:1", "--out", str(tmp_path / "sweep")])
    assert stop.value.code == 2
    assert "error: no Ray cluster answers at 127.0.0.1:1" in capsys.readouterr().err
    assert time.perf_counter() - started < 15
    assert not (tmp_path / "sweep").exists()  # nothing started


def test_without_ray_the_ray_back_end_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    from benchmarks.kinematic_vs_dynamic import main

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(BackendError, match=r"needs Ray, which is not installed here; pip install -e \"\.\[ray\]\"$"):
        run_cells(CELLS, tmp_path, backend="ray")
    with pytest.raises(SystemExit) as stop:
        main(["--quick", "--backend", "ray", "--out", str(tmp_path)])
    assert stop.value.code == 2 and INSTALL in capsys.readouterr().err


def _parse(argv: list[str]):
    parser = argparse.ArgumentParser(prog="sweep")
    parser.add_argument("--out", default=None)
    parser.add_argument("--jobs", type=int, default=None)
    add_backend_arguments(parser)
    args = parser.parse_args(argv)
    return args, check_backend_arguments(parser, args, "runs/default")


def test_backend_options_name_where_the_cells_go_and_refuse_what_does_not_fit(tmp_path, capsys, monkeypatch):
    assert _parse([])[1] == Path("runs/default")
    assert _parse(["--out", "a"])[1] == Path("a")
    args, storage = _parse(["--storage", str(tmp_path / "s"), "--jobs", "3"])
    assert storage == tmp_path / "s" and args.storage == str(storage)
    for argv, named in ((["--out", "a", "--storage", "b"], "--storage b and --out a name two directories"),
                        (["--address", "auto"], "--address is for --backend ray"),
                        (["--gpus-per-cell", "0.5"], "--gpus-per-cell is for --backend ray"),
                        (["--backend", "ray", "--gpus-per-cell", "0"], "is not a positive number")):
        with pytest.raises(SystemExit) as stop:
            _parse(argv)
        assert stop.value.code == 2 and named in capsys.readouterr().err
    # run_cells_from_args hands the options to run_cells as they were given.
    seen = {}
    monkeypatch.setattr("benchmarks.sweep.options.run_cells", lambda *a, **kw: seen.update(args=a, kwargs=kw))
    run_cells_from_args(CELLS, args, worker=train_cell)
    assert seen["args"] == (CELLS, str(storage), 3, train_cell)
    assert seen["kwargs"] == {"backend": "local", "address": None, "gpus_per_cell": 0.0}
