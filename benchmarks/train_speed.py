"""How fast the learner is, against the machine's own limit and against Stable-Baselines3.

    python -m benchmarks.train_speed updates           # update samples/s against a plain baseline and the matmul limit
    python -m benchmarks.train_speed threads           # the plain command alone and beside a busy core
    python -m benchmarks.train_speed batches [--model seven_link --mode torque --batch-sizes 4096 1024]
    python -m benchmarks.train_speed batches --candidate "C=" --candidate "U4=--updates-per-step 0.25"
    python -m benchmarks.train_speed env [--quick]     # the vector env (benchmarks.vector_speed)
    pip install -e ".[bench]" && python -m benchmarks.train_speed time-to-success [--seeds 1]
    python -m benchmarks.train_speed all               # every table, in one run

updates: samples/s of DDPG.update (one gradient step of critic and actor, soft
target update) at the defaults (batch 4096, bf16 autocast where the CPU has
AMX) against a plain baseline (eager fp32, batch 256, ReLUs that write a new
tensor, the critic's weight gradients computed in the actor step), each
optimisation of the update undone alone, and the ceiling the machine's own fp32
and bf16 matmul rates set for the same FLOPs, all in one process, 1 torch
thread, round-robin repeats, medians.

threads: steps/s of `python -m arm_mj.train` (2-link kinematic, 6,000 steps,
4,000 of them learning) with 1 and 2 torch threads and with the default
`--threads 0` (the count picked while training, agents/threads.py), alone and
beside one busy core (`python -c "while True: pass"`).

batches: steps/s of `python -m arm_mj.train` on one arm (default 7-link torque, 6,000
steps, 4,000 of them learning, 1 torch thread) at each update batch size, or for each
`--candidate NAME=FLAGS`, round-robin: what a learner's update costs where it counts, in
the plain command.

time-to-success: wall time (evaluation excluded) until the held-out success
(the same 100 goals) first reaches the threshold on the 2-link torque arm, for
our defaults and for SB3 TD3 given the same settings, read from DDPGConfig's
defaults: networks (512-64), discount, Gaussian noise, tau, batch, learning
rates, learning start, n-step return, 16 envs and the same gradient steps per
vector step.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from arm_mj.render.gl import ignore_gl_setting
from arm_mj.run.cli_support import OneLineParser, positive_float, positive_int, reports_errors

ENV_ID = "arm_mj/TwoLinkTorque-v0"
OBS_DIM, ACT_DIM = 13, 2  # the 2-link torque arm's observation (with velocities) and action
BASELINE = "baseline: eager fp32, batch 256, unfused"
"""the updates table's reference row, the update before any of its optimisations"""
AS_BASELINE, UNFUSED, BF16_RELU = "baseline update at ", "linear and ReLU unfused at ", "ReLU backward on bf16 at "
"""row-name prefixes: the update at that config with one optimisation undone"""


# --- updates ------------------------------------------------------------------------------

def _unfused(agent) -> None:
    """Each Linear and ReLU as separate ops (autocast's addmm, then the ReLU), and with a norm layer
    no layer fused."""
    from agents.networks import MLP

    for net in (agent.actor, agent.critic, agent.actor_target, agent.critic_target):
        for module in net.modules():
            if isinstance(module, MLP):
                module.fuse_cpu_bf16 = False


def _as_baseline(agent) -> None:
    """The baseline update: unfused, ReLUs that write a new tensor, and the actor step computing
    the critic's weight gradients."""
    import torch

    _unfused(agent)
    for net in (agent.actor, agent.critic, agent.actor_target, agent.critic_target):
        for module in net.modules():
            if isinstance(module, torch.nn.ReLU):
                module.inplace = False
    agent.critic.requires_grad_ = lambda requires_grad=True: agent.critic


@contextlib.contextmanager
def _bf16_relu_backward():
    """The fused layers' ReLU backward as threshold_backward on bf16, not on its int16 bits."""
    import torch

    from agents import fused

    int16 = fused._relu_backward
    fused._relu_backward = lambda grad, y: torch.ops.aten.threshold_backward(grad, y, 0)
    try:
        yield
    finally:
        fused._relu_backward = int16


def _update_rate(cfg, buffer, seconds: float, legacy: bool = False, unfused: bool = False,
                 bf16_relu_backward: bool = False) -> float:
    from agents import DDPG

    agent = DDPG(OBS_DIM, -np.ones(ACT_DIM), np.ones(ACT_DIM), cfg, device="cpu")
    if legacy:
        _as_baseline(agent)
    if unfused:
        _unfused(agent)
    with _bf16_relu_backward() if bf16_relu_backward else contextlib.nullcontext():
        for _ in range(3):  # warm-up: allocator and oneDNN kernels
            agent.update(buffer.sample(cfg.batch_size, cfg.n_step, cfg.gamma))
        done, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            agent.update(buffer.sample(cfg.batch_size, cfg.n_step, cfg.gamma))
            done += 1
        return done * cfg.batch_size / (time.perf_counter() - start)


def _flops_per_sample(cfg) -> float:
    """Matmul FLOPs of one update per sample: critic forward + backward (3 passes), target actor
    and target critic forwards, actor forward + backward through the critic (3 + 3 passes)."""
    def net(inputs, hidden, outputs):
        widths = (inputs, *hidden, outputs)
        return sum(2 * a * b for a, b in zip(widths, widths[1:]))

    critic = net(OBS_DIM + ACT_DIM, cfg.critic_hidden, 1)
    actor = net(OBS_DIM, cfg.actor_hidden, ACT_DIM)
    return 3 * critic + (actor + critic) + 3 * (actor + critic)


def _matmul_rate(dtype, batch: int, seconds: float) -> float:
    """FLOP/s of the first-layer-sized product (batch x 512 @ 512 x 64), the bulk of the update's work."""
    import torch

    a, b = torch.randn(batch, 512, dtype=dtype), torch.randn(512, 64, dtype=dtype)
    for _ in range(3):
        a @ b
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        a @ b
        done += 1
    return done * 2 * batch * 512 * 64 / (time.perf_counter() - start)


def updates(args) -> None:
    import torch

    from agents import DDPGConfig, ReplayBuffer
    from agents.ddpg import uses_bf16
    from arm_mj.run.config import default_agent_config
    from benchmarks.dmc_bridge import BRIDGE_AGENT

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(50_000, OBS_DIM, ACT_DIM, seed=0)
    n = 50_000
    buffer.add_batch(rng.standard_normal((n, OBS_DIM)), rng.uniform(-1, 1, (n, ACT_DIM)), rng.standard_normal(n),
                     rng.standard_normal((n, OBS_DIM)), rng.random(n) < 0.01, rng.random(n) < 0.005)
    default = DDPGConfig()
    rows = {
        BASELINE: DDPGConfig(batch_size=256, bf16=False),
        "fp32, batch 1024": DDPGConfig(batch_size=1024, bf16=False),
        f"defaults: batch {default.batch_size}, bf16 {uses_bf16(default, torch.device('cpu'))}": default,
        "bf16, batch 4096": DDPGConfig(batch_size=4096, bf16=True),
        # What the plain command trains with: the actor-rate decay and the saturation penalty on top.
        "the plain command's agent (2-link torque)": default_agent_config(),
        # The layer-norm option, and what it costs.
        "the defaults with layer norm (--norm layer)": DDPGConfig(norm="layer"),
        UNFUSED + "the layer-norm update": DDPGConfig(norm="layer"),
        AS_BASELINE + "the defaults (plain ReLUs, critic weight gradients)": default,
        UNFUSED + "the defaults": default,
        BF16_RELU + "the defaults": default,
        # The bridge's smaller, more frequent update (one of 512 per 2 transitions, 3-step targets).
        "the dm_control bridge's agent (batch 512)": DDPGConfig(**dict(BRIDGE_AGENT)),
    }
    rates = {name: [] for name in rows}
    limits = {"fp32 matmul limit": [], "bf16 matmul limit": []}
    flops = _flops_per_sample(default)
    for _ in range(args.repeats):
        for name, cfg in rows.items():
            rates[name].append(_update_rate(cfg, buffer, args.seconds,
                                             legacy=name == BASELINE or name.startswith(AS_BASELINE),
                                             unfused=name.startswith(UNFUSED),
                                             bf16_relu_backward=name.startswith(BF16_RELU)))
        limits["fp32 matmul limit"].append(_matmul_rate(torch.float32, default.batch_size, args.seconds) / flops)
        limits["bf16 matmul limit"].append(_matmul_rate(torch.bfloat16, default.batch_size, args.seconds) / flops)
    base = rates[BASELINE]
    print(f"\nDDPG.update samples/s, 512-64 actor and critic, obs {OBS_DIM}, 1 torch thread, {args.repeats} "
          f"round-robin repeats of {args.seconds:g} s, median; {flops / 1e6:.2f} MFLOP per sample; the ratio is "
          f"the median of each round's ratio to that round's baseline update, as this machine's speed drifts\n")
    print("| update | samples/s | × baseline |")
    print("|---|---:|---:|")
    for name, values in {**rates, **limits}.items():
        ratio = statistics.median(v / b for v, b in zip(values, base))
        print(f"| {name} | {statistics.median(values):,.0f} | {ratio:.2f} |")


# --- threads ------------------------------------------------------------------------------

def _plain_command_rate(threads: int, busy: bool, model: str = "two_link", mode: str = "kinematic",
                        extra: tuple[str, ...] = ()) -> float:
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    try:
        with tempfile.TemporaryDirectory() as out:
            command = [sys.executable, "-m", "arm_mj.train", "--model", model, "--mode", mode,
                       "--total-steps", "6000", "--eval-every", "6000", "--eval-episodes", "1",
                       "--learning-starts", "2000", "--threads", str(threads), "--out", f"{out}/run", "--no-progress",
                       *extra]
            env = dict(os.environ, OMP_NUM_THREADS=str(threads or os.cpu_count()))
            subprocess.run(command, check=True, capture_output=True, env=env)
            import json

            summary = json.loads(open(f"{out}/run/summary.json").read())
            return summary["steps_per_s"]
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()


def threads(args) -> None:
    rows = []
    for n in (1, 2, 0):
        alone = statistics.median(_plain_command_rate(n, False) for _ in range(args.repeats))
        beside = statistics.median(_plain_command_rate(n, True) for _ in range(args.repeats))
        rows.append((n, alone, beside))
    print(f"\nthe plain command (2-link kinematic, 6,000 steps, 4,000 learning, defaults), steps/s, "
          f"median of {args.repeats}\n")
    print("| torch threads (--threads) | alone | beside one busy core | kept | of the fastest alone |")
    print("|---|---:|---:|---:|---:|")
    best_alone = max(alone for _, alone, _ in rows)
    for n, alone, beside in rows:
        name = n or f"0: picked while training (up to {os.cpu_count()})"
        print(f"| {name} | {alone:,.0f} | {beside:,.0f} | {beside / alone:.0%} | {beside / best_alone:.0%} |")


def _candidates(args) -> dict[str, tuple[str, ...]]:
    """NAME -> train flags: each --candidate NAME=FLAGS, else one per --batch-sizes entry."""
    if args.candidate:
        return dict(args.candidate)
    return {f"batch {b:,}": ("--batch-size", str(b)) for b in args.batch_sizes}


def _candidate(text: str) -> tuple[str, tuple[str, ...]]:
    """'NAME=FLAGS' -> (NAME, the flags split as a shell would split plain words)."""
    name, sep, flags = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=FLAGS; write e.g. 'U4=--updates-per-step 0.25'")
    return name, tuple(flags.split())


def batches(args) -> None:
    candidates = _candidates(args)
    rates = {name: [] for name in candidates}
    for _ in range(args.repeats):
        for name, flags in candidates.items():
            rates[name].append(_plain_command_rate(1, False, args.model, args.mode, flags))
    first = next(iter(candidates))
    print(f"\nthe plain command ({args.model} {args.mode}, 6,000 steps, 4,000 learning, 1 torch thread, 16 arms), "
          f"steps/s, median of {args.repeats} round-robin repeats\n")
    print(f"| candidate | train flags | steps/s | × {first} |")
    print("|---|---|---:|---:|")
    for name, values in rates.items():
        ratio = statistics.median(v / f for v, f in zip(values, rates[first]))
        print(f"| {name} | `{' '.join(candidates[name]) or '(defaults)'}` | {statistics.median(values):,.0f} | {ratio:.2f} |")


# --- time to success ----------------------------------------------------------------------

def _held_out_success(policy, env) -> float:
    from arm_mj.run.heldout import evaluate

    summary, _ = evaluate(env, policy, episodes=100)
    return summary["success_rate"]


def _time_to_success_ours(budget: int, every: int, threshold: float, seed: int) -> list[tuple[int, float, float]]:
    from arm_mj.env.gym_env import make_env, make_vector_env
    from arm_mj.run.heldout import HeldOutEvaluator
    from arm_mj.run.config import default_agent_config
    from arm_mj.run.loop import RunSpec, Schedule, train_agent

    curve = []

    def record(step, summary, train_time_s):
        curve.append((step, train_time_s, summary["success_rate"]))
        print(f"  ours step {step}: success {summary['success_rate']:.0%} after {train_time_s / 60:.1f} min", flush=True)
        return summary["success_rate"] >= threshold

    with tempfile.TemporaryDirectory() as out:
        train_agent(RunSpec(lambda: make_vector_env("two_link", "torque", 16), default_agent_config(),
                            HeldOutEvaluator(make_env("two_link", "torque"), 100, lambda: make_env("two_link", "torque")),
                            out, Schedule.every(budget, every, 10**9), seed=seed, device="cpu", buffer_capacity=budget,
                            progress=False, on_evaluation=record))
    return curve


def _time_to_success_sb3(budget: int, every: int, threshold: float, seed: int) -> list[tuple[int, float, float]]:
    import gymnasium as gym
    from stable_baselines3 import TD3
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.noise import NormalActionNoise

    import arm_mj  # noqa: F401

    from arm_mj.run.config import default_agent_config

    # SB3 takes one constant learning rate: ours decays the actor's, theirs keeps actor_lr.
    cfg, num_envs = default_agent_config(), 16
    assert cfg.actor_lr == cfg.critic_lr and cfg.actor_hidden == cfg.critic_hidden  # SB3 takes one of each
    envs = make_vec_env(ENV_ID, n_envs=num_envs, seed=seed)
    eval_env = gym.make(ENV_ID)
    # One SB3 step is one step of all 16 envs; gradient_steps per step matches our updates per vector step.
    model = TD3(
        "MlpPolicy", envs, learning_rate=cfg.actor_lr, buffer_size=budget, learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size, tau=cfg.tau, gamma=cfg.gamma, train_freq=1,
        gradient_steps=max(1, round(cfg.updates_per_step * num_envs)), n_steps=cfg.n_step,
        policy_kwargs=dict(net_arch=list(cfg.actor_hidden)),
        action_noise=NormalActionNoise(np.zeros(2), cfg.noise_sigma * np.ones(2)), seed=seed, device="cpu", verbose=0,
    )
    curve, trained = [], 0.0
    while model.num_timesteps < budget:
        start = time.perf_counter()
        model.learn(total_timesteps=every, reset_num_timesteps=False)
        trained += time.perf_counter() - start
        rate = _held_out_success(lambda obs: model.predict(obs, deterministic=True)[0], eval_env)
        curve.append((model.num_timesteps, trained, rate))
        print(f"  SB3 TD3 step {model.num_timesteps}: success {rate:.0%} after {trained / 60:.1f} min", flush=True)
        if rate >= threshold:
            break
    return curve


def time_to_success(args) -> None:
    import torch

    torch.set_num_threads(1)
    results = {}
    for name, fn in (("arm_mj DDPG, defaults (16 arms)", _time_to_success_ours),
                     ("SB3 TD3, same settings (16 envs)", _time_to_success_sb3)):
        for seed in range(args.seeds):
            print(f"{name}, seed {seed}")
            results.setdefault(name, []).append(fn(args.budget, args.eval_every, args.threshold, seed))
    print(f"\n{ENV_ID}: wall time to {args.threshold:.0%} held-out success (100 goals, evaluated every "
          f"{args.eval_every:,} steps, evaluation time excluded), budget {args.budget:,} steps, 1 torch thread\n")
    print("| agent | seed | steps to threshold | training time to threshold (min) | best success seen |")
    print("|---|---:|---:|---:|---:|")
    for name, curves in results.items():
        for seed, curve in enumerate(curves):
            hit = next(((s, t) for s, t, r in curve if r >= args.threshold), None)
            best = max(r for _, _, r in curve)
            if hit:
                print(f"| {name} | {seed} | {hit[0]:,} | {hit[1] / 60:.2f} | {best:.0%} |")
            else:
                print(f"| {name} | {seed} | not within {curve[-1][0]:,} | > {curve[-1][1] / 60:.2f} | {best:.0%} |")


def env(args) -> None:
    from benchmarks import vector_speed

    vector_speed.main(["--quick"] if args.quick else [])


@reports_errors
def main(argv=None) -> int:
    ignore_gl_setting()  # before MuJoCo is imported: nothing here renders
    parser = OneLineParser(prog="python -m benchmarks.train_speed", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    # Each table's options, shared with `all`, which runs every table with them.
    timing = argparse.ArgumentParser(add_help=False)
    timing.add_argument("--repeats", type=positive_int, default=3, help="round-robin repeats, median quoted (default 3)")
    timing.add_argument("--seconds", type=positive_float, default=2.0, help="seconds per timing (default 2)")
    env_options = argparse.ArgumentParser(add_help=False)
    env_options.add_argument("--quick", action="store_true", help="the vector env table's short run")
    success = argparse.ArgumentParser(add_help=False)
    success.add_argument("--budget", type=positive_int, default=60_000, help="steps per run at most (default 60,000)")
    success.add_argument("--eval-every", type=positive_int, default=5_000, help="steps between evaluations (default 5,000)")
    success.add_argument("--threshold", type=positive_float, default=0.9,
                         help="held-out success to reach, in (0, 1] (default 0.9)")
    success.add_argument("--seeds", type=positive_int, default=1, help="seeds per agent (default 1)")
    arm = argparse.ArgumentParser(add_help=False)
    arm.add_argument("--model", default="seven_link", help="the arm, as train's --model (default seven_link)")
    arm.add_argument("--mode", default="torque", choices=["kinematic", "position", "torque"],
                     help="its actuation (default torque)")
    arm.add_argument("--batch-sizes", type=positive_int, nargs="+", default=[4096, 1024], metavar="B",
                     help="update batch sizes, the first the reference (default 4096 1024)")
    arm.add_argument("--candidate", action="append", type=_candidate, metavar="NAME=FLAGS",
                     help="a learner to time, as train flags, e.g. 'U4=--updates-per-step 0.25'; repeat it, the "
                          "first the reference (replaces --batch-sizes; '' flags: the defaults)")
    for name, parents in (("updates", [timing]), ("threads", [timing]), ("batches", [timing, arm]),
                          ("env", [env_options]),
                          ("time-to-success", [success]), ("all", [timing, env_options, success])):
        sub.add_parser(name, parents=parents, prog=f"{parser.prog} {name}")
    args = parser.parse_args(argv)
    if getattr(args, "threshold", 1.0) > 1.0:
        parser.error(f"--threshold {args.threshold} is not a success rate; give one in (0, 1], e.g. 0.9")
    if args.what == "batches":
        from arm_mj.env.models import load_arm

        load_arm(args.model, args.mode)  # a bad --model is one line here, not a failed subprocess per row
        for name, flags in _candidates(args).items():
            check = subprocess.run([sys.executable, "-m", "arm_mj.train", "--model", args.model, "--mode", args.mode,
                                    *flags, "--print-config"], capture_output=True, text=True)
            if check.returncode != 0:
                reason = (check.stderr.strip().splitlines() or ["train refused them"])[-1].removeprefix("error: ")
                parser.error(f"--candidate {name}: {reason}")
    if args.what in ("time-to-success", "all"):
        import importlib.util

        if importlib.util.find_spec("stable_baselines3") is None:
            parser.error("time-to-success compares with Stable-Baselines3, which is not installed; "
                         "pip install -e \".[bench]\" first")
    steps = {"updates": [updates], "threads": [threads], "batches": [batches], "env": [env], "time-to-success": [time_to_success],
             "all": [updates, env, threads, time_to_success]}[args.what]
    for step in steps:
        step(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
