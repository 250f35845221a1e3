"""Arm-steps per second (N x vector steps/s) of the native vector env
(`gym.make_vec(id, num_envs=N)`) beside Gymnasium's SyncVectorEnv and
AsyncVectorEnv of the single env, random actions, every mode of two_link and
three_link.

    python -m benchmarks.vector_speed [--quick] [--repeats 5] [--seconds 0.12]

Each cell (arm, mode, N) times every vectorizer `repeats` times, round-robin,
so that drift on a shared machine spreads over all of them, and quotes
medians. Sync runs for N <= 64 and Async for N = 2 and 4 (it starts one process
per arm). The "mj_step limit" of the dynamic modes is what MuJoCo alone
allows, timed in the same round-robin: the raw `mujoco.mj_step` rate of one arm
on one core, divided by the physics steps per control step, times the threads
the vector env steps on (at most N). The default run takes about 2 minutes;
--quick about 20 s.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import statistics
import time

import numpy as np

from arm_mj.render.gl import ignore_gl_setting
from arm_mj.run.cli_support import OneLineParser, positive_float, positive_int, reports_errors

MODELS = ("two_link", "three_link")
MODES = ("kinematic", "position", "torque")
OURS_N = (1, 4, 16, 64, 256)
SYNC_N = (1, 2, 4, 16, 64)
ASYNC_N = (2, 4)


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _time_vector(env, actions, seconds: float) -> float:
    """Arm-steps/s of `env` over about `seconds` of steps (autoreset inside the env)."""
    start = time.perf_counter()
    steps = 0
    while True:
        env.step(actions[steps % len(actions)])
        steps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds and steps >= 3:
            return env.num_envs * steps / elapsed


def _time_raw(model, data, seconds: float) -> float:
    """mujoco.mj_step calls per second of one arm on this core."""
    import mujoco

    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        mujoco.mj_step(model, data, 100)
        count += 100
    return count / (time.perf_counter() - start)


def _cell(model: str, mode: str, n: int, repeats: int, seconds: float, quick: bool, threads: int) -> dict[str, float]:
    """Median arm-steps/s of each vectorizer measured for `n` arms, and of the mj_step limit."""
    import gymnasium as gym
    import mujoco

    from arm_mj.env.dm_environment import build
    from arm_mj.env.registration import env_id

    name = env_id(model, mode)

    envs = {}
    # Async first: its workers fork before this cell starts any MuJoCo thread pool.
    if n in (ASYNC_N[:1] if quick else ASYNC_N):
        envs["async"] = gym.make_vec(name, num_envs=n, vectorization_mode="async")
    if n in SYNC_N:
        envs["sync"] = gym.make_vec(name, num_envs=n, vectorization_mode="sync")
    envs["ours"] = gym.make_vec(name, num_envs=n)
    size = envs["ours"].single_action_space.shape[0]
    actions = np.random.default_rng(0).uniform(-1, 1, (64, n, size)).astype(np.float32)
    timers = {key: (lambda env=env: _time_vector(env, actions, seconds)) for key, env in envs.items()}
    if mode != "kinematic":
        physics, _ = build(model, mode)
        mj_model, data = physics.model.ptr, mujoco.MjData(physics.model.ptr)
        mujoco.mj_forward(mj_model, data)
        scale = min(n, threads) / envs["ours"].unwrapped.n_sub_steps
        timers["limit"] = lambda: scale * _time_raw(mj_model, data, seconds)
    rates = {key: [] for key in timers}
    for env in envs.values():
        env.reset(seed=0)
        _time_vector(env, actions, 0.02)  # warm-up
    for _ in range(repeats):
        for key, timer in timers.items():
            rates[key].append(timer())
    for env in envs.values():
        env.close()
    return {key: statistics.median(values) for key, values in rates.items()}


@reports_errors
def main(argv=None) -> int:
    ignore_gl_setting()  # before MuJoCo is imported: nothing here renders
    parser = OneLineParser(prog="python -m benchmarks.vector_speed", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="N in 1, 2, 16, 256, one repeat, short timings (~30 s)")
    parser.add_argument("--repeats", type=positive_int, default=None,
                        help="round-robin repeats per cell (default 5; quick 1)")
    parser.add_argument("--seconds", type=positive_float, default=None,
                        help="seconds per timing (default 0.12; quick 0.05)")
    args = parser.parse_args(argv)
    repeats = args.repeats if args.repeats is not None else 1 if args.quick else 5
    seconds = args.seconds if args.seconds is not None else 0.05 if args.quick else 0.12
    counts = (1, 2, 16, 256) if args.quick else sorted(set(OURS_N) | set(ASYNC_N))

    import gymnasium as gym
    import mujoco

    import arm_mj  # noqa: F401  (registers the ids)
    from arm_mj.env.vector import default_threads

    threads = default_threads(max(counts))
    print(
        f"python {platform.python_version()}, torch {_version('torch')}, mujoco {mujoco.__version__}, "
        f"gymnasium {gym.__version__}, numpy {np.__version__}; {os.cpu_count()} CPUs; the vector env "
        f"steps on min(N, {threads}) threads; {repeats} round-robin repeats of {seconds} s, medians"
    )
    print()
    print("| arm | mode | N | ours | sync | async | mj_step limit | ours / sync |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    started = time.perf_counter()
    for model in MODELS:
        for mode in MODES:
            for n in counts:
                rates = _cell(model, mode, n, repeats, seconds, args.quick, threads)
                cells = [f"{rates[key]:,.0f}" if key in rates else "" for key in ("ours", "sync", "async", "limit")]
                cells.append(f"{rates['ours'] / rates['sync']:.1f}x" if "sync" in rates else "")
                print(f"| {model} | {mode} | {n} | " + " | ".join(cells) + " |", flush=True)
    print()
    print(f"arm-steps/s (N x vector steps/s); {time.perf_counter() - started:.0f} s in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
