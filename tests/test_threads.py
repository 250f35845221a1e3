"""The learner's thread count: picked by timing the updates, and never changing what is learned."""
import numpy as np
import pytest
import torch

from agents import DDPG, DDPGConfig, fused
from agents.ddpg import bf16_is_fast
from agents.threads import ThreadTuner, counts_agree, layer_widths


class FakeMachine:
    """A clock whose update times depend on the thread count: `rates[threads]` seconds per update."""

    def __init__(self, rates: dict[int, float]):
        self.rates, self.now, self.threads, self.calls = dict(rates), 0.0, None, []

    def set_threads(self, n: int) -> None:
        self.threads = n
        self.calls.append(n)

    def clock(self) -> float:
        return self.now

    def run(self, tuner: ThreadTuner, updates: int) -> list[int]:
        used = []
        for _ in range(updates):
            with tuner:
                used.append(self.threads)
                self.now += self.rates[self.threads]
        return used


def _tuner(machine: FakeMachine, max_threads: int = 2) -> ThreadTuner:
    return ThreadTuner(max_threads, set_threads=machine.set_threads, clock=machine.clock)


def test_on_an_idle_machine_the_tuner_moves_to_all_threads_at_its_first_probe_and_tries_one_ever_more_rarely():
    machine = FakeMachine({2: 0.020, 1: 0.028})
    tuner = _tuner(machine)
    used = machine.run(tuner, 5000)
    assert machine.calls[0] == 1  # it starts on the count that never collapses
    assert used[:16] == [1] * 16 and used[16:20] == [2] * 4 and tuner.current == 2
    # Then probes of one thread, 4 updates each, after 16, 48, 112, ..., 2032 and 4080 updates on two:
    # each probe that loses doubles the period.
    assert used[20:].count(1) == 4 * 8
    assert tuner.updates_on == {1: 16 + 32, 2: 5000 - 48}
    assert used[20 + 16:20 + 20] == [1] * 4 and used[20 + 4080 + 28:20 + 4080 + 32] == [1] * 4


def test_beside_a_busy_core_the_tuner_stays_on_one_thread_and_each_try_of_two_costs_one_update():
    machine = FakeMachine({2: 0.100, 1: 0.028})
    tuner = _tuner(machine)
    used = machine.run(tuner, 2000)
    assert tuner.current == 1
    # One update on two threads after 16, 48, 112, 240, 496 and 1008 updates on one: a probe
    # update twice as slow as the current median ends the probe.
    assert [i for i, n in enumerate(used) if n == 2] == [16, 49, 114, 243, 500, 1013]


def test_a_neighbour_arriving_mid_run_sends_the_tuner_to_one_thread_without_waiting_for_the_period():
    machine = FakeMachine({2: 0.020, 1: 0.028})
    tuner = _tuner(machine)
    machine.run(tuner, 1000)  # the period has grown to 512 updates
    assert tuner.current == 2
    machine.rates[2] = 0.100  # a busy process takes one core
    used = machine.run(tuner, 30)
    assert tuner.current == 1
    assert used.count(2) <= 8  # about half a window of slow updates before the probe
    machine.rates[2] = 0.020  # and leaves again
    machine.run(tuner, 3000)
    assert tuner.current == 2


def test_a_single_thread_budget_is_left_alone():
    machine = FakeMachine({1: 0.028})
    tuner = _tuner(machine, max_threads=1)
    assert set(machine.run(tuner, 300)) == {1}
    assert tuner.updates_on == {1: 300}
    with pytest.raises(ValueError, match="max_threads"):
        ThreadTuner(0, set_threads=machine.set_threads)


OBS_DIM, ACT_DIM, BATCH = 13, 3, 4096
CHAINS = ((OBS_DIM, 512, 64, ACT_DIM), (OBS_DIM + ACT_DIM, 512, 64, 1))  # DDPGConfig()'s networks, written out


def _updates_agree_across_counts(bf16: bool = False, obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM) -> bool:
    """Whether six default updates (in bf16 or fp32) leave the same state (and losses) on one thread, on two, and on a changing count."""
    rng = np.random.default_rng(0)
    batches = []
    for _ in range(6):
        from agents import ReplayBatch

        batches.append(ReplayBatch(rng.normal(size=(BATCH, obs_dim)).astype(np.float32),
                                   rng.uniform(-1, 1, (BATCH, act_dim)).astype(np.float32),
                                   rng.normal(size=BATCH).astype(np.float32),
                                   rng.normal(size=(BATCH, obs_dim)).astype(np.float32),
                                   rng.random(BATCH) < 0.02, rng.random(BATCH) < 0.02))
    before = torch.get_num_threads()

    def train(counts):
        agent = DDPG(obs_dim, -np.ones(act_dim), np.ones(act_dim), DDPGConfig(bf16=bf16), device="cpu", seed=3)
        losses = []
        for b, n in zip(batches, counts):
            torch.set_num_threads(n)
            losses.append(agent.update(b))
        return agent.state_dict(), losses

    def same(one, other):
        nets = all(torch.equal(other[net][key], value)
                   for net in ("actor", "critic", "actor_target", "critic_target", "obs_norm")
                   for key, value in one[net].items())
        optims = all(torch.equal(other[optim]["state"][slot][key], value)
                     for optim in ("actor_optim", "critic_optim")
                     for slot, state in one[optim]["state"].items() for key, value in state.items())
        return nets and optims

    try:
        one, one_losses = train([1] * 6)
        results = [train(counts) for counts in ([2] * 6, [2, 1, 2, 2, 1, 1])]
    finally:
        torch.set_num_threads(before)
    return all(losses == one_losses and same(one, state) for state, losses in results)


# bf16 is probed only where the CPU runs it natively: emulated, six updates take half a minute.
# The 2-link kinematic arm's widths too: there a probe on random rows said the bf16 products agree
# on an AVX512-BF16 EPYC, and the updates did not.
@pytest.mark.parametrize("obs_dim, act_dim", [(OBS_DIM, ACT_DIM), (9, 2)])
@pytest.mark.parametrize("bf16", [False, pytest.param(True, marks=pytest.mark.skipif(
    not bf16_is_fast(torch.device("cpu")), reason="no bf16 units on this CPU"))])
def test_the_probe_of_the_matrix_products_says_whether_the_update_gives_the_same_numbers_on_any_count(
        bf16, obs_dim, act_dim):
    """What makes it safe to change the count mid-run: where the probe says so, the state after
    some updates is bit for bit the same on one thread, two and a changing count; where it says
    not (an AVX-512 Xeon's MKL in fp32, an AVX512-BF16 EPYC's oneDNN in bf16), the update does
    differ, and the run does not tune. Each precision is probed in its own kernels."""
    chains = ((obs_dim, 512, 64, act_dim), (obs_dim + act_dim, 512, 64, 1))
    assert counts_agree(2, BATCH, chains, bf16=bf16) == _updates_agree_across_counts(bf16, obs_dim, act_dim)


_STRICT_CHILD = """
import sys
sys.path[:0] = [{root!r}, {tests!r}]
from agents.threads import counts_agree
import test_threads as t
print(counts_agree(2, t.BATCH, t.CHAINS), t._updates_agree_across_counts())
"""


@pytest.mark.skipif(not torch.backends.mkl.is_available(), reason="torch has no MKL here")
def test_with_mkl_told_to_keep_results_independent_of_the_count_any_count_learns_the_same(tmp_path):
    """The fix the run's note names: MKL_CBWR=AUTO,STRICT, set before the process's first product."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    tests = Path(__file__).parent
    out = subprocess.run([sys.executable, "-c", _STRICT_CHILD.format(root=str(tests.parent), tests=str(tests))],
                         env={**os.environ, "MKL_CBWR": "AUTO,STRICT"}, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True"]


def test_where_the_counts_disagree_the_run_stays_on_one_thread_and_says_why(tmp_path, monkeypatch, capsys):
    from arm_mj.run import training
    from arm_mj.run.config import TrainConfig, default_agent_config

    probed = []
    monkeypatch.setattr(training, "counts_agree",
                        lambda threads, batch, chains, bf16: probed.append((threads, batch, chains, bf16)) or False)
    agent_cfg = default_agent_config(batch_size=512, learning_starts=320)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        summary = training.train(TrainConfig(total_steps=640, eval_every=640, eval_episodes=2, threads=0,
                                             out=str(tmp_path / "run")), agent_cfg, progress=False)
        assert torch.get_num_threads() == 2  # given back as the caller had it
    finally:
        torch.set_num_threads(before)
    # The 2-link kinematic arm: 9 observations, 2 actions; the networks' widths as configured,
    # probed in the precision the updates run in.
    assert probed == [(2, 512, ((9, 512, 64, 2), (11, 512, 64, 1)), bf16_is_fast(torch.device("cpu")))]
    assert summary["update_threads"] == {}
    assert "round differently on 1 and 2 threads" in capsys.readouterr().err


@pytest.mark.skipif(not fused.AVAILABLE, reason="no oneDNN bf16 linear on this CPU")
def test_the_relu_backward_on_int16_bits_keeps_exactly_what_threshold_backward_keeps():
    torch.manual_seed(0)
    y = torch.relu(torch.randn(512, 64)).to(torch.bfloat16)
    y[0, :8] = torch.tensor([0.0, -0.0, 1e-40, 3.0e38, float("inf"), float("nan"), 0.0, 1.0], dtype=torch.bfloat16)
    grad = torch.randn(512, 64).to(torch.bfloat16)
    grad[1, :3] = torch.tensor([-0.0, float("inf"), float("nan")], dtype=torch.bfloat16)
    want = torch.ops.aten.threshold_backward(grad, y, 0)
    got = fused._relu_backward(grad, y)
    assert got.dtype == torch.bfloat16
    # Bit for bit, but for a NaN gradient passed through, whose payload the bf16 kernel changes.
    nan = torch.isnan(want)
    assert torch.equal(torch.isnan(got), nan) and nan.sum() == 1
    assert torch.equal(got.view(torch.int16)[~nan], want.view(torch.int16)[~nan])


def test_a_run_whose_tuner_switches_threads_every_few_updates_trains_the_same_run_as_one_thread(tmp_path, monkeypatch):
    import csv
    import functools

    from arm_mj.run import training
    from arm_mj.run.config import TrainConfig, default_agent_config

    # A tuner that probes every 3 updates and so changes the count all the time.
    monkeypatch.setattr(training, "ThreadTuner",
                        functools.partial(ThreadTuner, first_period=3, max_period=3, probe_updates=2, recent=2))
    agent_cfg = default_agent_config(batch_size=512, learning_starts=320)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        runs = {}
        for threads in (1, 0):
            cfg = TrainConfig(total_steps=2400, eval_every=1200, eval_episodes=3, threads=threads,
                              out=str(tmp_path / f"t{threads}"))
            runs[threads] = training.train(cfg, agent_cfg, progress=False)
        assert torch.get_num_threads() == 2  # given back as the caller had it
    finally:
        torch.set_num_threads(before)
    assert runs[1]["update_threads"] == {}
    used = runs[0]["update_threads"]
    per_batched_step = round(agent_cfg.updates_per_step * cfg.num_envs)  # updates per step of the 16 arms
    assert used["1"] > 10 and used["2"] > 10 and used["1"] + used["2"] == per_batched_step * ((2400 - 320) // 16 + 1)

    def rows(name, threads):
        with open(tmp_path / f"t{threads}" / name) as f:
            return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]

    for name in ("episodes.csv", "eval.csv"):
        assert rows(name, 0) == rows(name, 1)
    a = torch.load(tmp_path / "t0" / "checkpoint.pt", weights_only=True)["agent"]
    b = torch.load(tmp_path / "t1" / "checkpoint.pt", weights_only=True)["agent"]
    for net in ("actor", "critic"):
        assert all(torch.equal(a[net][k], b[net][k]) for k in a[net])


def test_the_probed_widths_are_the_agents_own_layers():
    agent = DDPG(OBS_DIM, -np.ones(ACT_DIM), np.ones(ACT_DIM), DDPGConfig(), device="cpu", seed=0)

    def widths(net):
        linears = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
        return (linears[0].in_features, *(m.out_features for m in linears))

    assert layer_widths(DDPGConfig(), OBS_DIM, ACT_DIM) == (widths(agent.actor), widths(agent.critic)) == CHAINS


def test_the_probe_rows_cancel_so_another_order_of_the_batch_sum_shows_even_in_bf16():
    """Why counts_agree probes the batch sums on `_cancelling` rows: a split of the sum between
    threads, emulated here as two half sums added, changes thousands of rounded bf16 results
    there, where on random rows it changes next to none (the rows an earlier probe used)."""
    from agents.threads import _cancelling

    def changed_by_a_split(x, g):
        x, g = x.float(), g.float()
        whole = (g.t() @ x).to(torch.bfloat16)
        halves = (g[:2048].t() @ x[:2048] + g[2048:].t() @ x[2048:]).to(torch.bfloat16)
        return int((whole != halves).sum())

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        gen = torch.Generator().manual_seed(0)
        x, g, g_signed = _cancelling(BATCH, (13, 512), gen, torch.bfloat16)
        assert x.shape == (BATCH, 13) and g.shape == g_signed.shape == (BATCH, 512)
        assert (g.double().t() @ x.double()).abs().max() < 1e-9  # zero but for float64's own rounding
        assert g_signed.double().sum(0).abs().max() < 1e-9
        assert changed_by_a_split(x, g) > 1000
        random_x, random_g = torch.randn(BATCH, 13, generator=gen), torch.randn(BATCH, 512, generator=gen)
        assert changed_by_a_split(random_x.to(torch.bfloat16), random_g.to(torch.bfloat16)) < 100
    finally:
        torch.set_num_threads(before)
