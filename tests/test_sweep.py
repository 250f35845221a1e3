"""The benchmark table code on tiny budgets: intervals, aggregation, resume, failures."""

import csv
import json

import numpy as np
import pytest

from benchmarks.sweep import Cell, aggregate, iqm_interval, markdown, run_cells

TINY_AGENT = (("actor_hidden", (16,)), ("critic_hidden", (16,)), ("batch_size", 16), ("learning_starts", 50))


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 seeds: the two lowest and the two highest are cut, (0.2 + 0.3 + 0.5 + 0.6) / 4 = 0.4.
    assert iqm_interval([1.0, 0.0, 0.3, 0.9, 0.1, 0.6, 0.2, 0.5])[0] == pytest.approx(0.4)
    # 6 seeds: one cut from each end, (0.2 + 0.4 + 0.6 + 0.8) / 4 = 0.5; an outlier moves it nothing.
    assert iqm_interval([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])[0] == pytest.approx(0.5)
    assert iqm_interval([-50.0, 0.2, 0.4, 0.6, 0.8, 1.0])[0] == pytest.approx(0.5)
    # Fewer than 4 seeds: nothing is cut, the IQM is the mean.
    assert iqm_interval([0.5, 0.9, 0.7])[0] == pytest.approx(0.7)


def test_iqm_interval_holds_the_iqm_and_is_reproducible():
    values = [0.1, 0.5, 0.55, 0.6, 0.9, 0.95]
    iqm, low, high = iqm_interval(values, reps=500)
    assert min(values) <= low < iqm < high <= max(values)
    # Seeded: the same table each time, and the caller's global numpy draws untouched.
    np.random.seed(5)
    expected_draw = np.random.rand()
    np.random.seed(5)
    assert [iqm_interval(values, reps=500) for _ in range(3)] == [(iqm, low, high)] * 3
    assert np.random.rand() == expected_draw
    assert iqm_interval(values, reps=500, seed=1) != (iqm, low, high)
    narrow = iqm_interval(values, reps=500, confidence=0.5)
    assert low <= narrow[1] <= narrow[2] <= high
    assert iqm_interval([0.9, 0.9, 0.9]) == pytest.approx((0.9, 0.9, 0.9))  # no spread: a zero-width interval
    assert iqm_interval([0.7]) == pytest.approx((0.7, 0.7, 0.7))
    # Two seeds, 0 and 1: a resample is {0, 0}, {0, 1} or {1, 1}, so the 95% interval spans both.
    assert iqm_interval([0.0, 1.0]) == pytest.approx((0.5, 0.0, 1.0))


def _summary(success, steps_to_80, steps=1000):
    return {"final_eval": {"success_rate": success, "median_steps_to_success": 60.0, "mean_final_distance": 0.01},
            "steps_to_80pct_success": steps_to_80, "wall_time_s": 120.0, "total_steps": steps}


def test_aggregate_and_markdown_have_a_row_per_cell():
    cells = [Cell("two_link", mode, seed) for mode in ("kinematic", "torque") for seed in range(3)]
    summaries = [_summary(s, 800 if s >= 0.8 else None) for s in (1.0, 0.9, 0.95, 0.5, 0.9, 0.7)]
    table = aggregate(cells, summaries)
    assert [r["row"] for r in table] == ["two_link kinematic", "two_link torque"]
    assert table[0]["success_iqm"] == pytest.approx(0.95) and table[0]["success_mean"] == pytest.approx(0.95)
    assert table[0]["steps_to_80pct"] == 800 and table[0]["reached_80pct"] == "3/3"
    assert table[1]["steps_to_80pct"] is None and table[1]["reached_80pct"] == "1/3"
    assert (table[1]["success_iqm"], table[1]["success_iqm_low"], table[1]["success_iqm_high"]) == \
        iqm_interval([0.5, 0.9, 0.7])
    lines = markdown(table).splitlines()
    assert len(lines) == 2 + len(table)
    assert "IQM [95% CI: rliable's stratified bootstrap]" in lines[0]
    low, high = 100 * table[0]["success_iqm_low"], 100 * table[0]["success_iqm_high"]
    assert lines[2].startswith(f"| two_link kinematic | 3 | 1,000 | 95% [{low:.0f}, {high:.0f}] |")
    assert "| – (1/3) |" in lines[3]


def test_steps_to_80_is_the_median_with_unfinished_seeds_counted_beyond_the_budget():
    cells = [Cell("two_link", "torque", seed) for seed in range(3)]
    table = aggregate(cells, [_summary(0.9, 600), _summary(0.9, 400), _summary(0.7, None)])
    assert table[0]["steps_to_80pct"] == 600 and table[0]["reached_80pct"] == "2/3"
    assert "| 600 (2/3) |" in markdown(table)
    two = aggregate(cells[:2], [_summary(0.9, 400), _summary(0.7, None)])
    assert two[0]["steps_to_80pct"] is None  # half the seeds: the median lies beyond the budget


def test_sweep_runs_resumes_and_never_reruns_a_finished_cell(tmp_path):
    cells = [Cell("two_link", "kinematic", seed, total_steps=400, agent=TINY_AGENT, eval_episodes=2) for seed in (0, 1)]
    first = run_cells(cells, tmp_path, jobs=1)
    assert first.cells == cells and first.failures == [] and first.failure_line() is None
    assert [s["total_steps"] for s in first.summaries] == [400, 400]
    finished = tmp_path / cells[0].name / "summary.json"
    stamp = finished.stat().st_mtime_ns
    # Cell 1 "killed" after its checkpoint: summary gone, checkpoint kept.
    (tmp_path / cells[1].name / "summary.json").unlink()
    again = run_cells(cells, tmp_path, jobs=1)
    assert finished.stat().st_mtime_ns == stamp  # read back, not retrained
    assert again.summaries[1]["final_eval"] == first.summaries[1]["final_eval"]
    assert json.loads((tmp_path / cells[1].name / "summary.json").read_text())["total_steps"] == 400


def test_a_failed_cell_is_reported_and_the_others_finish(tmp_path, capsys):
    good = Cell("two_link", "kinematic", 0, total_steps=400, agent=TINY_AGENT, eval_episodes=2)
    bad = Cell("no_such_arm", "kinematic", 0, total_steps=400, agent=TINY_AGENT, eval_episodes=2)
    result = run_cells([bad, good], tmp_path, jobs=1)
    assert result.cells == [good] and result.summaries[0]["total_steps"] == 400
    [(cell, cause)] = result.failures
    assert cell == bad and "no_such_arm" in cause and "\n" not in cause
    assert result.failure_line() == f"1 of 2 cells failed: {bad.name}: {cause}"
    assert f"failed: {bad.name}: {cause}" in capsys.readouterr().err  # printed as it happened
    assert "Traceback" in (tmp_path / bad.name / "failure.txt").read_text()


def test_the_process_pool_reports_failures_as_in_process_runs_do(tmp_path, capsys):
    broken = [Cell("no_such_arm", "kinematic", seed, total_steps=400, eval_episodes=2) for seed in (0, 1)]
    pool = run_cells(broken, tmp_path / "pool", jobs=2)
    alone = run_cells(broken, tmp_path / "alone", jobs=1)
    assert pool.cells == [] and pool.failures == alone.failures and len(pool.failures) == 2
    assert capsys.readouterr().err.count("failed: no_such_arm-kinematic-s") == 4


def test_table_only_tabulates_finished_cells_and_names_the_rest(tmp_path, capsys):
    from benchmarks.kinematic_vs_dynamic import main

    out = tmp_path / "sweep"
    for name, success in (("two_link-kinematic-s0", 1.0), ("two_link-kinematic-s1", 0.9)):
        (out / name).mkdir(parents=True)
        (out / name / "summary.json").write_text(json.dumps(_summary(success, 800, steps=50_000)))
    args = ["--models", "two_link", "--modes", "kinematic", "--seeds", "3", "--no-tutorial-row", "--out", str(out)]
    assert main([*args, "--table-only"]) == 0
    printed = capsys.readouterr().out
    assert "1 of 3 cells not finished, left out: two_link-kinematic-s2" in printed
    assert "| two_link kinematic | 2 | 50,000 | 95% [90, 100] |" in (out / "table.md").read_text()
    assert not (out / "two_link-kinematic-s2").exists()  # nothing was trained
    assert main(["--models", "three_link", "--modes", "torque", "--out", str(out), "--table-only"]) == 1


def test_a_finished_cell_trained_under_other_agent_settings_is_refused_not_tabulated(tmp_path, capsys):
    from arm_mj.run.loop import RunMismatchError
    from benchmarks.kinematic_vs_dynamic import main
    from benchmarks.sweep import finished_summary

    out = tmp_path / "sweep"
    cell = Cell("two_link", "torque", 0)
    run = out / cell.name
    run.mkdir(parents=True)
    (run / "summary.json").write_text(json.dumps(_summary(1.0, 800, steps=50_000)))
    agent = cell.agent_config().to_dict()
    (run / "config.json").write_text(json.dumps({"run": {}, "agent": agent}))
    assert finished_summary(cell, out)["total_steps"] == 50_000  # the same settings and budget: read back
    # A cell trained when the torque mode's actor rate did not decay.
    (run / "config.json").write_text(json.dumps({"run": {}, "agent": {**agent, "actor_lr_final": None}}))
    with pytest.raises(RunMismatchError, match=r"actor_lr_final None \(wanted 0\.0001\)"):
        finished_summary(cell, out)
    with pytest.raises(SystemExit):
        main(["--models", "two_link", "--modes", "torque", "--seeds", "1", "--no-tutorial-row", "--out", str(out),
              "--table-only"])
    err = capsys.readouterr().err
    assert "other agent settings" in err and "Give the table a new --out" in err and "Traceback" not in err
    assert not (out / "table.md").exists()
    (run / "config.json").write_text('{"run": {}, "agent": {"gamma"')  # cut short
    with pytest.raises(RunMismatchError, match="is not a run's config"):
        finished_summary(cell, out)


def test_a_finished_cell_of_a_shorter_budget_is_resumed_to_the_table_s_and_a_longer_one_refused(tmp_path):
    from arm_mj.run.loop import RunMismatchError
    from benchmarks.sweep import finished_summary

    cells = [Cell("two_link", "kinematic", 0, total_steps=steps, agent=TINY_AGENT, eval_episodes=2) for steps in (200, 400)]
    run = tmp_path / cells[0].name
    run_cells(cells[:1], tmp_path, jobs=1)
    assert finished_summary(cells[0], tmp_path)["total_steps"] == 208  # 13 steps of 16 arms
    assert finished_summary(cells[1], tmp_path) is None  # the budget grew: unfinished
    longer = run_cells(cells[1:], tmp_path, jobs=1)
    assert longer.failures == [] and longer.summaries[0]["total_steps"] == 400
    steps = [int(r["step"]) for r in csv.DictReader(open(run / "eval.csv"))]
    assert steps[0] <= 208 < steps[-1] == 400  # one run, extended: its 208-step evaluation kept
    with pytest.raises(RunMismatchError, match="trained for 400 steps, more than the 200"):
        finished_summary(cells[0], tmp_path)


def test_failure_counts_are_made_again_for_a_resumed_cell_and_leave_evaluation_json_alone(tmp_path):
    from benchmarks.n_links import COUNTS_FILE, failure_counts

    short, longer = (Cell("two_link", "kinematic", 0, total_steps=steps, agent=TINY_AGENT, eval_episodes=2)
                     for steps in (200, 400))
    run = tmp_path / short.name
    first_run = run_cells([short], tmp_path, jobs=1)
    (run / "evaluation.json").write_text('{"user": "a 500-goal evaluation"}')
    (first,) = failure_counts([short], first_run.summaries, tmp_path, 2)
    assert first["trained_steps"] == 208 and first["episodes"] == 2
    stamp = (run / COUNTS_FILE).stat().st_mtime_ns
    failure_counts([short], first_run.summaries, tmp_path, 2)
    assert (run / COUNTS_FILE).stat().st_mtime_ns == stamp  # read back
    resumed = run_cells([longer], tmp_path, jobs=1)  # the same cell, resumed to 400 steps
    (grown,) = failure_counts([longer], resumed.summaries, tmp_path, 2)
    assert grown["trained_steps"] == 400  # the final policy's counts, not the 208-step one's
    (more_goals,) = failure_counts([longer], resumed.summaries, tmp_path, 3)
    assert more_goals["episodes"] == 3
    assert json.loads((run / "evaluation.json").read_text()) == {"user": "a 500-goal evaluation"}


def test_the_failure_table_sums_counts_over_seeds_and_lists_each_seed_s_saturated_share():
    from benchmarks.n_links import failure_markdown

    cells = [Cell("two_link", "kinematic", seed, total_steps=200, agent=TINY_AGENT) for seed in (0, 1)]
    counts = [{"episodes": 500, "failures_never_reached": 3, "failures_reached_not_held": 480,
               "failures_ended_at_joint_limit": 7, "saturated_share_after_reach": 0.9946},
              {"episodes": 500, "failures_never_reached": 2, "failures_reached_not_held": 4,
               "failures_ended_at_joint_limit": 1, "saturated_share_after_reach": 0.0}]
    last = failure_markdown(cells, counts).splitlines()[-1]
    assert last == f"| {cells[0].row} | 1000 | 5 | 484 | 8 | 99 / 0 |"


def test_a_cell_killed_before_its_first_checkpoint_is_set_aside_and_started_afresh(tmp_path):
    from benchmarks.sweep.cells import set_aside_unstarted

    cell = tmp_path / "two_link-torque-s0"
    cell.mkdir()
    (cell / "episodes.csv").write_text("episode,step\n1,200\n")
    set_aside_unstarted(cell)
    assert not cell.exists()
    assert (tmp_path / "two_link-torque-s0.unstarted-1" / "episodes.csv").read_text() == "episode,step\n1,200\n"
    resumable = tmp_path / "three_link-torque-s0"
    resumable.mkdir()
    for name in ("checkpoint.pt", "episodes.csv"):
        (resumable / name).write_text("x")
    set_aside_unstarted(resumable)  # a checkpoint: the cell resumes from it, in place
    assert sorted(p.name for p in resumable.iterdir()) == ["checkpoint.pt", "episodes.csv"]
