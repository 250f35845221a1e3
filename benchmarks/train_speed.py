"""Training speed of our DDPG against Stable-Baselines3, in one run.

    pip install -e ".[bench]"
    python -m benchmarks.train_speed throughput [--steps 3000]
    python -m benchmarks.train_speed time-to-success [--budget 60000] [--threshold 0.9]

throughput: training steps per second (env step + one gradient update) of our
agent and of SB3's DDPG on arm_mj/TwoLinkTorque-v0, with the same networks
(512-64 actor and critic), batch size and learning start, timed after the
warm-up; round-robin repeats, median.

time-to-success: wall time until the held-out success rate (our evaluation,
the same 100 goals) first reaches the threshold, for our defaults and for SB3
TD3 with RL-Zoo-style MuJoCo defaults (400-300 networks, 10k random steps,
Gaussian noise 0.1, lr 1e-3, batch 256), both on the 2-link torque arm,
evaluated every `--eval-every` steps; evaluation time is not counted.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

ENV_ID = "arm_mj/TwoLinkTorque-v0"


def _make_env():
    import gymnasium as gym

    import arm_mj  # noqa: F401

    return gym.make(ENV_ID)


class _NoEvaluation:
    """An evaluator for a run that is only timed."""

    fields = ()

    def __call__(self, policy, step):
        return {}

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass

    def close(self):
        pass


def _ours_throughput(steps: int, warmup: int) -> float:
    import tempfile

    from agents import DDPGConfig
    from arm_mj.run.loop import Schedule, train_agent

    cfg = DDPGConfig(learning_starts=warmup, batch_size=256)
    with tempfile.TemporaryDirectory() as out:
        # The random warm-up steps make no updates and are not in the learning time.
        result = train_agent(_make_env, cfg, _NoEvaluation(), out, Schedule(warmup + steps, (), 10**9), seed=0,
                             device="cpu", buffer_capacity=warmup + steps, progress=False)
    return steps / result.learning_time_s


def _sb3_ddpg_throughput(steps: int, warmup: int) -> float:
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.noise import NormalActionNoise

    env = _make_env()
    model = SB3DDPG(
        "MlpPolicy", env, learning_starts=warmup, batch_size=256, buffer_size=warmup + steps, train_freq=1,
        gradient_steps=1, policy_kwargs=dict(net_arch=dict(pi=[512, 64], qf=[512, 64])),
        action_noise=NormalActionNoise(np.zeros(2), 0.2 * np.ones(2)), seed=0, device="cpu", verbose=0,
    )
    model.learn(total_timesteps=warmup)  # warm-up: random actions, no updates, not timed
    start = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def throughput(args) -> None:
    import torch

    rates = {"arm_mj DDPG (agents/)": [], "SB3 DDPG": []}
    for _ in range(args.repeats):
        rates["arm_mj DDPG (agents/)"].append(_ours_throughput(args.steps, args.warmup))
        rates["SB3 DDPG"].append(_sb3_ddpg_throughput(args.steps, args.warmup))
    ours = statistics.median(rates["arm_mj DDPG (agents/)"])
    print(f"\n{ENV_ID}, 512-64 actor and critic, batch 256, {args.steps} timed steps after {args.warmup} "
          f"random ones, {args.repeats} round-robin repeats, torch threads {torch.get_num_threads()}\n")
    print("| agent | training steps/s (median) | runs | × SB3 DDPG |")
    print("|---|---:|---|---:|")
    sb3 = statistics.median(rates["SB3 DDPG"])
    for name, values in rates.items():
        median = statistics.median(values)
        print(f"| {name} | {median:,.0f} | {', '.join(f'{v:.0f}' for v in values)} | {median / sb3:.2f} |")
    del ours


def _evaluate_sb3(model, env) -> float:
    from arm_mj.run.heldout import evaluate

    summary, _ = evaluate(env, lambda obs: model.predict(obs, deterministic=True)[0], episodes=100)
    return summary["success_rate"]


def _time_to_success_sb3(budget: int, every: int, threshold: float) -> list[tuple[int, float, float]]:
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    env, eval_env = _make_env(), _make_env()
    model = TD3(
        "MlpPolicy", env, learning_rate=1e-3, buffer_size=1_000_000, learning_starts=10_000, batch_size=256,
        train_freq=1, gradient_steps=1, policy_kwargs=dict(net_arch=[400, 300]),
        action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)), seed=0, device="cpu", verbose=0,
    )
    curve, trained = [], 0.0
    while model.num_timesteps < budget:
        start = time.perf_counter()
        model.learn(total_timesteps=every, reset_num_timesteps=False)
        trained += time.perf_counter() - start
        rate = _evaluate_sb3(model, eval_env)
        curve.append((model.num_timesteps, trained, rate))
        print(f"  SB3 TD3 step {model.num_timesteps}: success {rate:.0%} after {trained / 60:.1f} min", flush=True)
        if rate >= threshold:
            break
    return curve


def _time_to_success_ours(budget: int, every: int, threshold: float) -> list[tuple[int, float, float]]:
    import tempfile

    from agents import DDPGConfig
    from arm_mj.run.heldout import HeldOutEvaluator
    from arm_mj.run.loop import Schedule, train_agent

    curve = []

    def record(step, summary, train_time_s):
        curve.append((step, train_time_s, summary["success_rate"]))
        print(f"  ours step {step}: success {summary['success_rate']:.0%} after {train_time_s / 60:.1f} min", flush=True)
        return summary["success_rate"] >= threshold

    with tempfile.TemporaryDirectory() as out:
        train_agent(_make_env, DDPGConfig(), HeldOutEvaluator(_make_env(), 100), out,
                    Schedule.every(budget, every, 10**9), seed=0, device="cpu", buffer_capacity=budget,
                    progress=False, on_evaluation=record)
    return curve


def time_to_success(args) -> None:
    results = {}
    for name, fn in (("arm_mj DDPG, defaults", _time_to_success_ours), ("SB3 TD3, RL-Zoo-style", _time_to_success_sb3)):
        print(name)
        results[name] = fn(args.budget, args.eval_every, args.threshold)
    print(f"\n{ENV_ID}: time to {args.threshold:.0%} held-out success (100 goals, evaluated every "
          f"{args.eval_every:,} steps, evaluation time excluded), budget {args.budget:,} steps\n")
    print("| agent | steps to threshold | training time to threshold (min) | best success seen |")
    print("|---|---:|---:|---:|")
    for name, curve in results.items():
        hit = next(((s, t) for s, t, r in curve if r >= args.threshold), None)
        best = max(r for _, _, r in curve)
        if hit:
            print(f"| {name} | {hit[0]:,} | {hit[1] / 60:.1f} | {best:.0%} |")
        else:
            print(f"| {name} | not within {curve[-1][0]:,} | > {curve[-1][1] / 60:.1f} | {best:.0%} |")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.train_speed", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    t = sub.add_parser("throughput")
    t.add_argument("--steps", type=int, default=3000)
    t.add_argument("--warmup", type=int, default=1000)
    t.add_argument("--repeats", type=int, default=3)
    s = sub.add_parser("time-to-success")
    s.add_argument("--budget", type=int, default=60_000)
    s.add_argument("--eval-every", type=int, default=5_000)
    s.add_argument("--threshold", type=float, default=0.9)
    args = parser.parse_args(argv)
    throughput(args) if args.what == "throughput" else time_to_success(args)


if __name__ == "__main__":
    main()
