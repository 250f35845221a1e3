"""benchmarks.probes.actor_polish: more actor steps against a trained run's frozen critic."""

import json
import os
import subprocess
import sys

import pytest
import torch

TINY = ["--actor-hidden", "32", "--critic-hidden", "32", "--batch-size", "32", "--learning-starts", "100",
        "--eval-episodes", "2", "--no-progress", "--num-envs", "1", "--search-candidates", "4"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("polish") / "run"
    result = subprocess.run([sys.executable, "-m", "arm_mj.train", "--model", "two_link", "--mode", "kinematic",
                             "--total-steps", "300", "--eval-every", "300", "--out", str(out), *TINY],
                            env=dict(os.environ, OMP_NUM_THREADS="1"), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return out


def _agent(run):
    from arm_mj.env.gym_env import make_env
    from arm_mj.run import checkpoint
    from arm_mj.run.policy import agent_from_state

    state = checkpoint.load(run)
    env = make_env("two_link", "kinematic")
    env.close()
    return agent_from_state(state, env.action_space), state


def test_polish_moves_the_actor_and_nothing_else(tiny_run):
    from benchmarks.probes.actor_polish import polish

    agent, state = _agent(tiny_run)
    before = {name: {k: v.clone() for k, v in net.state_dict().items()}
              for name, net in (("actor", agent.actor), ("critic", agent.critic), ("actor_target", agent.actor_target),
                                ("critic_target", agent.critic_target), ("obs_norm", agent.obs_norm))}
    updates = agent.num_updates
    polish(agent, state["buffer"]["obs"], 5, 1e-3)
    after = {"actor": agent.actor, "critic": agent.critic, "actor_target": agent.actor_target,
             "critic_target": agent.critic_target, "obs_norm": agent.obs_norm}
    for name, net in after.items():
        same = all(torch.equal(before[name][k], v) for k, v in net.state_dict().items())
        assert same == (name != "actor"), name
    assert agent.num_updates == updates  # actor steps are not training updates: no target moved
    assert all(group["lr"] == 1e-3 for group in agent.actor_optim.param_groups)
    assert all(p.requires_grad for p in agent.critic.parameters())


def test_no_updates_gives_back_the_runs_own_evaluation_and_leaves_the_checkpoint(tiny_run, tmp_path, capsys):
    from arm_mj import evaluate
    from benchmarks.probes import actor_polish

    saved = (tiny_run / "checkpoint.pt").read_bytes()
    assert actor_polish.main(["--checkpoint", str(tiny_run), "--updates", "0", "--episodes", "3"]) == 0
    polished = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert evaluate.main(["--checkpoint", str(tiny_run), "--episodes", "3", "--out", str(tmp_path / "e.json")]) == 0
    own = json.loads((tmp_path / "e.json").read_text())
    assert polished["actor_updates"] == 0 and polished["episodes"] == 3
    for key in actor_polish.SUMMARY_KEYS:
        assert polished[key] == own[key], key
    assert actor_polish.main(["--checkpoint", str(tiny_run), "--updates", "3", "--episodes", "2", "--lr", "1e-3"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["lr"] == 1e-3
    assert (tiny_run / "checkpoint.pt").read_bytes() == saved


def test_a_bad_rate_is_refused_by_name(tiny_run, capsys):
    from benchmarks.probes import actor_polish

    with pytest.raises(SystemExit) as exit_info:
        actor_polish.main(["--checkpoint", str(tiny_run), "--lr", "0"])
    assert exit_info.value.code == 2
    assert "--lr" in capsys.readouterr().err
