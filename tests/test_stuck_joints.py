"""benchmarks.probes.stuck_joints: the actor and critic at the states where a policy presses a joint on its stop."""

import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from agents import DDPG, DDPGConfig
from arm_mj.run.heldout import EVAL_SEED


@pytest.mark.parametrize("mode", ["kinematic", "torque"])
def test_an_actor_saturated_on_the_elbow_is_reported_pressing_it_into_its_stop(mode):
    from arm_mj.env.gym_env import make_env
    from benchmarks.probes.stuck_joints import stuck_joints

    env = make_env("two_link", mode)
    try:
        agent = DDPG(env.observation_space.shape[0], env.action_space.low, env.action_space.high,
                     DDPGConfig(actor_hidden=(8,), critic_hidden=(8,), obs_norm=False), device="cpu")
        final = [m for m in agent.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():  # the elbow's output at u = -6 whatever the state: folded onto its lower stop
            final.weight.zero_()
            final.bias.copy_(torch.tensor([0.0, -6.0]))
        found = stuck_joints(agent, env, episodes=4, gammas=(0.0, 0.99))
        obs, _ = env.reset(seed=EVAL_SEED)  # goal 0 by hand: sum of gamma^t r_t
        expected, discount, done = 0.0, 1.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(agent.act(obs, explore=False))
            expected, discount, done = expected + discount * reward, discount * 0.9, terminated or truncated
    finally:
        env.close()
    assert [s.goal for s in found] == [0, 1, 2, 3] and all(s.joint == 1 for s in found)
    assert all(s.presses for s in found)
    np.testing.assert_allclose([s.pre_tanh for s in found], -6.0, atol=1e-5)
    # Staying put costs the distance every step, for ever: reward / (1 - gamma) with gamma 0.9.
    assert all(s.stay_value < 0 for s in found)
    assert all(np.isfinite(s.dq_press) and np.isfinite(s.q) for s in found)
    # From the same starts the planned pose holds each goal and is worth more at the learner's gamma;
    # pressed on the stop for the whole episode, the policy's return is under the value of staying there.
    assert all(s.plan_success and s.plan_return > s.policy_return for s in found)
    assert all(s.policy_return < 0 for s in found)
    assert found[0].policy_return == pytest.approx(expected, rel=1e-12)
    # At gamma 0 a return is its first reward; at 0.9 it is the learner's.
    for s in found:
        assert set(s.other_discounts) == {0.0, 0.99}
        assert s.other_discounts[0.99][0] < s.policy_return < 0  # pressed for ever: more steps count at 0.99
    env = make_env("two_link", mode)
    try:
        obs, _ = env.reset(seed=EVAL_SEED)
        _, first_reward, *_ = env.step(agent.act(obs, explore=False))
    finally:
        env.close()
    assert found[0].other_discounts[0.0][0] == pytest.approx(first_reward, rel=1e-12)


def test_the_cli_reads_a_checkpoint_and_prints_a_row_per_stuck_joint(tmp_path, capsys):
    from benchmarks.probes import stuck_joints

    out = tmp_path / "run"
    tiny = ["--actor-hidden", "32", "--critic-hidden", "32", "--batch-size", "32", "--learning-starts", "100",
            "--eval-episodes", "2", "--no-progress", "--num-envs", "1"]
    result = subprocess.run([sys.executable, "-m", "arm_mj.train", "--model", "two_link", "--mode", "kinematic",
                             "--total-steps", "200", "--eval-every", "200", "--out", str(out), *tiny],
                            env=dict(os.environ, OMP_NUM_THREADS="1"), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert stuck_joints.main(["--checkpoint", str(out), "--episodes", "3", "--gammas", "0.99"]) == 0
    printed = capsys.readouterr().out
    rows = [line for line in printed.splitlines() if line.startswith("| ") and line[2].isdigit()]
    if rows:
        assert f"{len(rows)} stuck joints on" in printed
        assert "at gamma 0.99, the planned pose's discounted return is higher than the policy's on" in printed
    else:
        assert "no goal of 3 was missed with a joint on its stop" in printed
    with pytest.raises(SystemExit):
        stuck_joints.main(["--checkpoint", str(out), "--gammas", "1.0"])
    assert "--gammas must lie in [0, 1)" in capsys.readouterr().err
