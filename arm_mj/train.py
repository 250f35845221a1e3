"""Train DDPG on an arm.

    python -m arm_mj.train --model three_link.xml [--mode torque] [--total-steps N] [--seed S]
    python -m arm_mj.train --resume runs/two_link-kinematic-random-s0

Every field of TrainConfig and of the agent's DDPGConfig is an option
(--gamma, --batch-size, --actor-hidden 512 64, ...).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import typing


def _add_dataclass_options(parser: argparse.ArgumentParser, cls, title: str, skip=()) -> None:
    from agents.config import field_docstrings

    group = parser.add_argument_group(title)
    helps = dict(field_docstrings(cls))
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        if field.name in skip:
            continue
        flag = "--" + field.name.replace("_", "-")
        hint = hints[field.name]
        default = field.default
        help_text = f"{helps.get(field.name, '')} (default: {default})"
        if hint is bool:
            group.add_argument(flag, action=argparse.BooleanOptionalAction, default=None, help=help_text)
            continue
        origin_args = typing.get_args(hint)
        if typing.get_origin(hint) is tuple:
            group.add_argument(flag, type=int, nargs="+", default=None, help=help_text)
            continue
        base = next((a for a in origin_args if a is not type(None)), hint) if origin_args else hint
        group.add_argument(flag, type=base, default=None, help=help_text)


def _overrides(args: argparse.Namespace, cls) -> dict:
    return {f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if getattr(args, f.name, None) is not None}


def build_parser() -> argparse.ArgumentParser:
    from agents import DDPGConfig
    from arm_mj.training import TrainConfig

    parser = argparse.ArgumentParser(
        prog="python -m arm_mj.train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its last checkpoint")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_dataclass_options(parser, TrainConfig, "run")
    _add_dataclass_options(parser, DDPGConfig, "agent (DDPG)")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from agents import DDPGConfig
    from arm_mj.training import TrainConfig

    train_cfg = TrainConfig(**_overrides(args, TrainConfig))
    if train_cfg.video:
        from arm_mj.render import choose_gl_backend

        choose_gl_backend()
    from arm_mj.training import default_agent_config, train

    agent_cfg = default_agent_config(train_cfg.mode, **_overrides(args, DDPGConfig))
    if args.resume is None:
        resolved = train_cfg.resolved()
        print(f"training {resolved.model} ({resolved.mode}, {resolved.goal_mode} goals) for "
              f"{resolved.total_steps:,} steps, seed {resolved.seed}, into {resolved.out}")
        print(agent_cfg.describe())
    else:
        print(f"resuming {args.resume}")
    summary = train(train_cfg, agent_cfg, resume=args.resume, progress=not args.no_progress)
    final = summary["final_eval"]
    print(json.dumps({k: final.get(k) for k in ("step", "success_rate", "median_steps_to_success", "mean_final_distance")}))
    print(f"wrote {summary['checkpoint']}, summary.json, episodes.csv, eval.csv, tb/ and plots: "
          + ", ".join(summary["plots"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
