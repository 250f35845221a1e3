"""Single-environment random-action steps per second, every arm x mode, beside
dm_control's reacher-easy and Gymnasium's Reacher-v5 in the same run.

    python -m benchmarks.env_speed [--steps 4000] [--repeats 5] [--links 2 3 4 5 6 7 8]

Each environment is timed `repeats` times, round-robin so that drift on a
shared machine spreads over all of them; the table quotes medians and ratios
to dm_control reacher-easy measured in the same run.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

from arm_mj.render.gl import ignore_gl_setting
from arm_mj.run.cli_support import OneLineParser, positive_int, reports_errors


def _time_dm_env(env, actions) -> float:
    env.reset()
    start = time.perf_counter()
    for action in actions:
        if env.step(action).last():
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def _time_gym(env, actions) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def _cases(links=None):
    """(label, timing note, interface, factory, action size)."""
    import gymnasium as gym
    from dm_control import suite

    import arm_mj  # noqa: F401
    from arm_mj.env import dm_environment as environment
    from arm_mj.env.registration import env_id

    cases = [("dm_control reacher-easy", "0.02 s, 1 physics step", "dm_env", lambda: suite.load("reacher", "easy"), 2)]
    try:
        gym.make("Reacher-v5").close()
        cases.append(("Gymnasium Reacher-v5", "0.02 s, 2 physics steps", "gym", lambda: gym.make("Reacher-v5"), 2))
    except Exception as err:  # gymnasium[mujoco] not installed
        print(f"skipping Gymnasium Reacher-v5: {err}")
    cases.append(
        (
            "two_link torque, dm_control timing",
            "0.02 s, 1 physics step",
            "dm_env",
            lambda: environment.load("two_link", "torque", control_dt=0.02, physics_dt=0.02, seed=0),
            2,
        )
    )
    from arm_mj.env.registration import LINKS

    for model, n in LINKS.items():  # two_link ... eight_link
        if links is not None and n not in links:
            continue
        for mode in ("kinematic", "position", "torque"):
            timing = "0.1 s, kinematic" if mode == "kinematic" else "0.1 s, 20 physics steps"
            cases.append((f"{model} {mode}", timing, "dm_env", lambda m=model, md=mode: environment.load(m, md, seed=0), n))
            cases.append((f"{model} {mode}", timing, "gym", lambda m=model, md=mode: gym.make(env_id(m, md)), n))
    return cases


@reports_errors
def main(argv=None) -> int:
    ignore_gl_setting()  # before MuJoCo is imported: nothing here renders
    parser = OneLineParser(prog="python -m benchmarks.env_speed", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=positive_int, default=4000, help="steps per timing (default 4000)")
    parser.add_argument("--repeats", type=positive_int, default=5, help="timings per environment, median quoted (default 5)")
    parser.add_argument("--links", type=int, nargs="+", default=None, choices=range(2, 9), metavar="N",
                        help="arms to time (default: every one, 2 to 8 links)")
    args = parser.parse_args(argv)

    cases = _cases(args.links)
    envs = [factory() for _, _, _, factory, _ in cases]
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, size=(args.steps, n)).astype(np.float32) for *_, n in cases]
    rates = [[] for _ in cases]
    for _ in range(args.repeats):
        for i, ((_, _, interface, _, _), env) in enumerate(zip(cases, envs)):
            timer = _time_dm_env if interface == "dm_env" else _time_gym
            rates[i].append(timer(env, actions[i]))
    medians = [statistics.median(r) for r in rates]
    reference = medians[0]

    print(f"\n{platform.processor() or platform.machine()}, python {platform.python_version()}, "
          f"{args.repeats} x {args.steps} steps, median steps/s\n")
    print("| environment | control step | interface | steps/s | × dm_control reacher |")
    print("|---|---|---|---:|---:|")
    for (label, timing, interface, _, _), rate in zip(cases, medians):
        print(f"| {label} | {timing} | {interface} | {rate:,.0f} | {rate / reference:.2f} |")
    for env in envs:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
