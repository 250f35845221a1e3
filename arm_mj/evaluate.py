"""Evaluate a trained checkpoint on the held-out goals.

    python -m arm_mj.evaluate --checkpoint runs/two_link-kinematic-random-s0 [--episodes 100] [--out eval.json]
    python -m arm_mj.evaluate --checkpoint RUN --set validation   # the goals hyperparameters are chosen on
    python -m arm_mj.evaluate --checkpoint RUN --critic-search 64   # the greedy action, or a better one the critic finds

Success is the hold rule met before the time limit. Prints and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from arm_mj.run.cli_support import (OneLineParser, non_empty, non_negative_float, non_negative_int, positive_int,
                                    reports_errors)


@reports_errors
def main(argv=None) -> int:
    parser = OneLineParser(prog="python -m arm_mj.evaluate", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, type=non_empty, help="checkpoint.pt or its run directory")
    parser.add_argument("--episodes", type=positive_int, default=100, help="held-out goals (default 100)")
    parser.add_argument("--set", dest="goal_set", choices=("test", "validation"), default="test",
                        help="goal set: test, the one figures are reported on (default), or validation, the one "
                             "training evaluates on and hyperparameters are chosen on")
    parser.add_argument("--out", type=non_empty, help="JSON file to write (default: <run dir>/evaluation.json); "
                                                     "never one of the run's own files")
    parser.add_argument("--critic-search", type=non_negative_int, default=0, metavar="K",
                        help="act with the greedy action unless the critic values one of K uniform random actions "
                             "more by over --search-margin (arm_mj.run.policy.CriticSearchPolicy); 0: the greedy "
                             "actor alone, DDPG's policy (default)")
    parser.add_argument("--search-margin", type=non_negative_float, default=0.3,
                        help="how much more the critic must value a candidate than the greedy action (default 0.3)")
    args = parser.parse_args(argv)
    run_dir = Path(args.checkpoint) if Path(args.checkpoint).is_dir() else Path(args.checkpoint).parent
    out = Path(args.out) if args.out else run_dir / "evaluation.json"
    if out.is_dir():
        parser.error(f"--out {out} is a directory: name a .json file")
    from arm_mj.run.rundir import check_not_run_file

    check_not_run_file(out)

    from arm_mj.render.gl import ignore_gl_setting

    ignore_gl_setting()  # evaluation renders nothing: MUJOCO_GL is no concern of it
    from arm_mj.run.checkpoint import write_json
    from arm_mj.env.gym_env import make_env
    from arm_mj.run.heldout import HeldOutEvaluator
    from arm_mj.run.policy import CriticSearchPolicy, load_policy

    policy, env, cfg = load_policy(args.checkpoint)
    acting = "greedy actor"
    if args.critic_search:
        policy = CriticSearchPolicy(policy.agent, args.critic_search, args.search_margin)
        acting = f"critic search: {args.critic_search} candidates, margin {args.search_margin}"
    # 100 envs in lockstep, one batched actor forward per step: the same episodes as one env at a time.
    evaluator = HeldOutEvaluator(env, args.episodes, lambda: make_env(cfg.model, cfg.mode, **cfg.env_kwargs()),
                                 goal_set=args.goal_set)
    summary, results = evaluator.run(policy)
    evaluator.close()
    summary = {"checkpoint": str(args.checkpoint), "model": cfg.model, "mode": cfg.mode,
               "goal_mode": cfg.goal_mode, "goal_set": args.goal_set, "policy": acting, **summary}
    # Printed first: a write that fails must not lose the evaluation.
    print(json.dumps(summary, indent=2), flush=True)
    try:
        write_json(out, {**summary, "episodes_detail": [r.__dict__ for r in results]})
    except OSError as err:
        raise OSError(f"cannot write {out} ({err.strerror or err}); the evaluation is printed above: "
                      f"pass --out to a writable file to keep its per-episode detail") from None
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
