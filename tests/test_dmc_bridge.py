"""The dm_control bridge on tiny budgets: the adapter, exact resume, the table from partial results."""

import json

import numpy as np
import pytest

pytest.importorskip("dm_control")

from agents.rng import get_rng_state, set_rng_state  # noqa: E402
from benchmarks.dmc_bridge import (  # noqa: E402
    BRIDGE_AGENT, BridgeRun, DmControlEnv, build_parser, final_returns, final_table, main, run, specs_from_args,
    table)

TINY = (("actor_hidden", (16,)), ("critic_hidden", (16,)), ("batch_size", 16), ("learning_starts", 200),
        ("buffer_size", 5000), ("her_fraction", 0.0))  # the suite has no goal to relabel


def test_adapter_is_a_gymnasium_env_with_the_suite_time_limit():
    env = DmControlEnv("reacher", "easy", seed=0)
    obs, _ = env.reset()
    assert obs.shape == env.observation_space.shape == (6,)
    steps, truncated, terminated = 0, False, False
    while not (truncated or terminated):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert 0.0 <= reward <= 1.0
        steps += 1
    assert (steps, truncated, terminated) == (1000, True, False)


def test_random_state_replays_the_next_episode():
    env = DmControlEnv("reacher", "hard", seed=3)
    env.reset()
    saved = get_rng_state(env.np_random)
    first, _ = env.reset()
    set_rng_state(env.np_random, saved)
    again, _ = env.reset()
    np.testing.assert_array_equal(first, again)


def test_a_cut_short_run_resumes_to_the_same_returns(tmp_path, capsys):
    whole = run(BridgeRun("easy", 0, (1000, 2000), eval_episodes=1, save_every=1000, agent=TINY), tmp_path / "whole")
    run(BridgeRun("easy", 0, (1000,), eval_episodes=1, save_every=1000, agent=TINY), tmp_path / "cut")
    capsys.readouterr()
    resumed = run(BridgeRun("easy", 0, (1000, 2000), eval_episodes=1, save_every=1000, agent=TINY), tmp_path / "cut")
    assert "resuming" in capsys.readouterr().out  # not trained again from scratch
    assert set(whole["returns"]) == {"1000", "2000"}
    assert resumed["returns"] == whole["returns"]
    # A finished run is read back, not trained again.
    again = run(BridgeRun("easy", 0, (1000, 2000), eval_episodes=1, save_every=1000, agent=TINY), tmp_path / "cut")
    assert again == json.loads((tmp_path / "cut" / "reacher-easy-s0" / "returns.json").read_text())


def test_the_final_policy_is_measured_again_on_fresh_episodes(tmp_path):
    run(BridgeRun("easy", 0, (1000,), eval_episodes=1, save_every=1000, agent=TINY), tmp_path)
    run(BridgeRun("easy", 1, (500,), eval_episodes=1, save_every=500, agent=TINY), tmp_path)  # short of the budget
    returns = final_returns(tmp_path / "reacher-easy-s0", "easy", 0, 1000, 2)
    assert len(returns) == 2 and all(0.0 <= r <= 1000.0 for r in returns)
    saved = json.loads((tmp_path / "reacher-easy-s0" / "final_eval.json").read_text())
    assert saved == {"step": 1000, "returns": returns}
    text = final_table(tmp_path, ["easy", "hard"], 1000, 2).splitlines()
    mean = sum(returns) / 2
    assert text[2] == (f"| reacher-easy | s0: {mean:.0f} ({sum(r < 500 for r in returns)}) "
                       f"| {mean:.0f} [{mean:.0f}, {mean:.0f}], mean {mean:.0f} (1 seed) |")
    assert text[3] == "| reacher-hard | – | – |"
    with pytest.raises(ValueError, match=r"at step 500, not the budget 1,000: finish the run"):
        final_returns(tmp_path / "reacher-easy-s1", "easy", 1, 1000, 2)
    # Read back, not measured again: a changed file is what the table shows.
    (tmp_path / "reacher-easy-s0" / "final_eval.json").write_text(json.dumps({"step": 1000, "returns": [600.0, 400.0]}))
    assert final_table(tmp_path, ["easy"], 1000, 2).splitlines()[2].startswith("| reacher-easy | s0: 500 (1) |")


def test_table_averages_the_seeds_that_reached_each_step(tmp_path):
    for seed, returns in enumerate([{"100": 500.0, "200": 900.0}, {"100": 300.0}]):
        d = tmp_path / f"reacher-easy-s{seed}"
        d.mkdir()
        (d / "returns.json").write_text(json.dumps({"returns": returns}))
    text = table(tmp_path, ["easy", "hard"], [100, 200, 300])
    lines = text.splitlines()
    assert len(lines) == 4
    # IQM [95% CI], mean ± std: with 2 seeds the IQM is their mean, and a resample is
    # {300, 300}, {300, 500} or {500, 500}.
    assert lines[2] == ("| reacher-easy | 400 [300, 500], mean 400 ± 141 (2 seeds) "
                        "| 900 [900, 900], mean 900 (1 seed) | – | 964 ± 12 |")
    assert lines[3] == "| reacher-hard | – | – | – | 974 ± 16 |"


def test_a_run_dir_refuses_another_learner(tmp_path):
    run(BridgeRun("easy", 0, (1000,), eval_episodes=1, save_every=1000, agent=TINY), tmp_path)
    other = TINY + (("gamma", 0.99),)
    # Read back (returns.json) and resumed (checkpoint.pt) runs are both guarded.
    with pytest.raises(ValueError, match=r"differs in gamma\).*its own --out"):
        run(BridgeRun("easy", 0, (1000,), eval_episodes=1, save_every=1000, agent=other), tmp_path)
    (tmp_path / "reacher-easy-s0" / "returns.json").unlink()
    with pytest.raises(ValueError, match=r"differs in gamma\)"):
        run(BridgeRun("easy", 0, (1000, 2000), eval_episodes=1, save_every=1000, agent=other), tmp_path)


def test_gamma_option_changes_one_field_and_the_default_directory():
    bridge = dict(BRIDGE_AGENT)
    assert (bridge["gamma"], bridge["n_step"], bridge["batch_size"], bridge["updates_per_step"],
            bridge["her_fraction"]) == (0.99, 3, 512, 0.5, 0.0)
    specs, out = specs_from_args(build_parser().parse_args(["--gamma", "0.9", "--tasks", "easy", "--seeds", "2"]))
    assert [s.name for s in specs] == ["reacher-easy-s0", "reacher-easy-s1"]
    assert {s.agent for s in specs} == {(("gamma", 0.9), ("n_step", 3), ("batch_size", 512), ("updates_per_step", 0.5),
                                         ("her_fraction", 0.0))}
    assert out.as_posix() == "runs/dmc_bridge_gamma0.9"
    specs, out = specs_from_args(build_parser().parse_args([]))
    assert {s.agent for s in specs} == {BRIDGE_AGENT} and len(specs) == 6 and out.as_posix() == "runs/dmc_bridge"


def test_the_cli_names_another_learner_in_one_line(tmp_path, monkeypatch):
    from agents import DDPGConfig

    run_dir = tmp_path / "reacher-easy-s0"
    run_dir.mkdir()
    saved = {**DDPGConfig(**dict(BRIDGE_AGENT)).to_dict(), "gamma": 0.5}
    (run_dir / "returns.json").write_text(json.dumps({"returns": {}, "agent": saved}))
    monkeypatch.setattr("torch.set_num_threads", lambda n: None)  # the one cell runs in this process
    with pytest.raises(SystemExit, match=r"^error: .*differs in gamma\); .*its own --out$"):
        main(["--quick", "--tasks", "easy", "--out", str(tmp_path)])
