"""How much harder is reaching with real dynamics than with the tutorial's kinematic
arm, for the same learner? Trains our DDPG on every arm x mode x seed at the
default budgets and tabulates the held-out results.

    python -m benchmarks.kinematic_vs_dynamic [--seeds 3] [--jobs 2] [--out runs/kinematic_vs_dynamic]
    python -m benchmarks.kinematic_vs_dynamic --quick          # a smoke check, minutes
    python -m benchmarks.kinematic_vs_dynamic --models two_link --modes kinematic torque
    python -m benchmarks.kinematic_vs_dynamic --models two_link --modes kinematic --ablation   # what each fix buys
    python -m benchmarks.kinematic_vs_dynamic --backend ray --address auto --storage /shared/kvd   # on a Ray cluster

Re-running the same command resumes: finished cells are read back, a killed
cell continues from its checkpoint, whichever back-end ran it; a cell that fails is
named with its cause and left out of the table. Writes table.md, table.csv and a
learning curve per cell into the output directory, and prints the table: the
held-out success as the IQM over seeds with rliable's stratified bootstrap interval.
"""

from __future__ import annotations

import argparse
import time

from agents.config import ADDITIONS
from arm_mj.render.gl import ignore_gl_setting
from arm_mj.run.cli_support import OneLineParser, reports_errors
from benchmarks.sweep import (Cell, add_sweep_arguments, check_backend_arguments, check_unique, finished_cells,
                              report_end, write_table)

TUTORIAL_SETUP = (
    *ADDITIONS.items(),
    ("noise", "none"), ("bootstrap_terminations", True), ("learning_starts", 30_000),
    ("actor_hidden", (300,)), ("critic_hidden", (300,)), ("batch_size", 32), ("buffer_size", 30_000),
    ("gamma", 0.9), ("tau", 0.01), ("obs_norm", False), ("updates_per_step", 1), ("bf16", False),
)
"""the tutorial's DDPG: no exploration noise, done never masked, learning once 30,000 transitions
are stored (its MEMORY_CAPACITY), one hidden layer of 300 units, batch 32, and none of the plain
learner's additions (agents.config.ADDITIONS), so both learning rates stay at 1e-3, with no decay"""


FIXES = (
    ("+noise", ("noise",)),
    ("+done-masking", ("bootstrap_terminations",)),
    ("+early-learning", ("learning_starts", "buffer_size")),
    ("+our-networks-batch", ("actor_hidden", "critic_hidden", "batch_size", "updates_per_step", "bf16")),
    ("+obs-norm", ("obs_norm",)),
    ("+actor-decay", ("actor_lr_final", "actor_lr_decay_updates")),
    ("+saturation-penalty", ("saturation_l2",)),
    ("+held-uniform-search", ("random_eps", "random_repeat", "search_candidates")),
    ("+hindsight", ("her_fraction",)),
)
"""our changes to the tutorial's DDPG, as the config fields each one sets: an ablation row
takes TUTORIAL_SETUP and sets one group to the plain learner's value"""


def _with_fix(agent: tuple, fields: tuple) -> tuple:
    import dataclasses

    from arm_mj.run.config import default_agent_config

    ours = dataclasses.asdict(default_agent_config())
    merged = dict(agent)
    merged.update({name: ours[name] for name in fields})
    return tuple(merged.items())


def _learning_sooner(agent: tuple) -> tuple:
    """The quick budget (3,000 steps) would never reach a 30,000-transition wait: learn from 1,000."""
    return tuple((k, 1000 if k in ("learning_starts", "buffer_size") else v) for k, v in agent)


def cells_for(models, modes, seeds: int, quick: bool, tutorial_row: bool, ablation: bool = False) -> list[Cell]:
    budget = 3000 if quick else None
    episodes = 10 if quick else 100
    cells = [Cell(model, mode, seed, budget, eval_episodes=episodes) for model in models for mode in modes
             for seed in range(seeds)]
    if tutorial_row:
        # In quick mode, the tutorial-faithful row and its ablation rows alike.
        shrink = _learning_sooner if quick else (lambda agent: agent)
        agent = shrink(TUTORIAL_SETUP)
        cells += [Cell("two_link", "kinematic", seed, budget, goal_mode="square", label="tutorial-faithful two_link kinematic",
                       agent=agent, eval_episodes=episodes, num_envs=1) for seed in range(seeds)]
        cells += [Cell("two_link", "kinematic", seed, budget, goal_mode="square", label="ours two_link kinematic square",
                       eval_episodes=episodes) for seed in range(seeds)]
        if ablation:
            cells += [Cell("two_link", "kinematic", seed, budget, goal_mode="square", label=f"tutorial-faithful {fix}",
                           agent=shrink(_with_fix(TUTORIAL_SETUP, fields)), eval_episodes=episodes,
                           num_envs=1)
                      for fix, fields in FIXES for seed in range(seeds)]
    return cells


@reports_errors
def main(argv=None) -> int:
    ignore_gl_setting()  # before MuJoCo is imported: the cells render nothing
    from arm_mj.env.models import MODES, load_arm

    parser = OneLineParser(prog="python -m benchmarks.kinematic_vs_dynamic", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=["two_link", "three_link"],
                        help="bundled arms or MJCF files (default two_link three_link)")
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    parser.add_argument("--quick", action="store_true", help="3,000-step cells and 10 held-out goals: a smoke check")
    parser.add_argument("--no-tutorial-row", action="store_true", help="skip the tutorial-faithful comparison rows")
    parser.add_argument("--ablation", action="store_true",
                        help="add a row per fix: the tutorial-faithful setup with that one of our changes")
    add_sweep_arguments(parser, "runs/kinematic_vs_dynamic[_quick]")
    args = parser.parse_args(argv)
    check_unique(parser, args, "--models", "--modes")
    for model in args.models:
        load_arm(model, "kinematic")  # a bad name or file: one line before any cell starts
    out = check_backend_arguments(parser, args, "runs/kinematic_vs_dynamic" + ("_quick" if args.quick else ""))
    if args.ablation and args.no_tutorial_row:
        parser.error("--ablation adds to the tutorial-faithful row: drop --no-tutorial-row")
    cells = cells_for(args.models, args.modes, args.seeds, args.quick, not args.no_tutorial_row, args.ablation)
    started = time.perf_counter()
    collected = finished_cells(cells, args, parser)
    if collected is None:
        return 1
    cells, summaries, failed = collected
    _, text, curves = write_table(cells, summaries, out)
    print(text)
    return report_end(cells, failed, started, f"{out / 'table.md'}, {out / 'table.csv'} and {curves} curves")


if __name__ == "__main__":
    raise SystemExit(main())
