"""The training run's configuration: one dataclass, every field documented, and the
defaults the plain command uses per arm and actuator mode."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from agents import DDPGConfig
from arm_mj.env.registration import LINKS as ARM_LINKS

def _generated_arm_steps(n: int, mode: str) -> int:
    """The plain budget of a generated n-link arm: 200,000 steps per link beyond the first for the
    kinematic and torque arms. At 4 to 6 links their curves still rose at 100,000 per link and level
    off by twice it (4 links: 84.2 / 84.3 % mean at 300k, 87.7 / 88.9 % at 600k; 5 links: 73.8 /
    73.2 % at 400k, 82.1 / 82.2 % at 800k; 6 links: torque 48.8 % at 500k, 72.8 % at 1M; 500
    goals, RESULTS "0.13.0" to "0.15.0"; kinematic, three seeds in bf16, an interquartile mean of
    47.6 % at 500k and 71.9 % at 1M, RESULTS "0.31.0, eleventh session"). At 7 links the 100k
    rule looked short too: the kinematic seed 0 went 59 -> 76 -> 77 % of 100 goals over its last
    120k; the torque seed 0 held 57-70 % from 420k (63 % at 600k), level within 100 goals' noise.
    Both take the rule, and 500 goals at 1.2M bear it out on three seeds, each trained to 600k then
    resumed to 1.2M (bf16, Zen 4): the interquartile mean went from 50.4 to 72.7 % (kinematic) and
    from 27.6 to 69.7 % (torque; RESULTS "0.31.0", tenth and eleventh sessions). 8 links follow it:
    three seeds between 700k and 1.4M went from an interquartile mean of 23.9 to 61.8 %
    (kinematic, two still rising at 1.4M) and from 14.9 to 55.2 % (torque; RESULTS "0.31.0",
    twelfth and thirteenth sessions).
    The position arms keep 100,000 per link: the 4-link one, resumed to 600k, gained 0.7 points of
    mean (RESULTS "0.14.0")."""
    per_link = 200_000 if mode in ("kinematic", "torque") else 100_000
    return per_link * (n - 1)


DEFAULT_STEPS = {
    ("two_link", "kinematic"): 60_000,
    ("two_link", "position"): 60_000,
    ("two_link", "torque"): 60_000,
    ("three_link", "kinematic"): 250_000,
    ("three_link", "position"): 150_000,
    ("three_link", "torque"): 150_000,
    # The registry's names, not arm_mj.env.generate's: that module imports mujoco, which reads
    # MUJOCO_GL at import, and the CLIs parse their flags before any GL is chosen.
    **{(model, mode): _generated_arm_steps(n, mode) for model, n in ARM_LINKS.items() if n >= 4
       for mode in ("kinematic", "position", "torque")},
    # 300k per link: the three gamma 0.95 seeds of its plain command (ARM_AGENT_DEFAULTS), resumed
    # from 800k, gained 0.8 / 4.6 / 2.4 points (89.6 / 93.2 / 90.6 %, mean 91.1 against 88.5;
    # benchmarks/RESULTS.md, "0.30.0").
    ("five_link", "kinematic"): 1_200_000,
}
"""the budget the plain command trains for (benchmarks/RESULTS.md has what each reaches; the 2- and
3-link curves were still rising at 0.4.0's 40k and 100k, and the faster update of 0.5.0 pays for more);
250,000 for the 3-link kinematic arm, whose three seeds went from 89.6 / 89.6 / 93.4 % at 150k to
93.6 / 93.6 / 94.2 % (RESULTS, "0.9.0"); the generated arms of 4 to 8 links by `_generated_arm_steps`:
at 0.4.0's 50,000 steps per link the 4-link curves were still rising, and from 150k to 300k a seed went
from 69.4 to 83.0 % held-out success (kinematic) and from 77.8 to 88.6 % (torque; RESULTS, "0.7.0")"""

MIN_EVAL_EVERY = 5_000
"""floor on the default evaluation interval: one held-out evaluation costs up to
100 x 200 greedy steps, so a tenth of a tiny budget would spend the run evaluating"""

AGENT_DEFAULTS: dict = {"actor_lr_final": 1e-4, "actor_lr_decay_updates": 3_750, "saturation_l2": 1.0}
"""DDPGConfig fields the plain command sets in every mode, under any the user gives. An actor
that keeps chasing a flat critic on the goal chatters off it: its rate decays to the DDPG paper's
1e-4 over 3,750 updates (60,000 transitions at the default replay ratio, one update of 4,096
samples per 16 transitions). Made for the kinematic arm in 0.2.0; in 0.6.0 the 3-link position
seed that never held a goal and the 2-link torque seed below its bar had the same chatter, and
the table with the decay in every mode is benchmarks/RESULTS.md, "0.6.0". The saturation penalty
(0.10.0): two of seven 2-link kinematic seeds still chattered from the start, flipping between
saturated actions (pre-tanh outputs past 10, where tanh passes no gradient from the critic) on and
off the goal; pulling the pre-tanh outputs back let both hold (RESULTS, "0.10.0"). The pull starts
at |u| = 4 (DDPGConfig.saturation_knee, 0.11.0): at 2 it cost the 3-link torque arm 2.4 points, at 4
it did not, and its table is the better one (RESULTS, "0.11.0")."""

MODE_AGENT_DEFAULTS: dict[str, dict] = {
    # A policy pressing a folded joint of the kinematic arm on its stop never
    # sees what unfolding does, as Gaussian noise around a saturated action
    # stays on that side: one exploring step in ten is uniform
    # (benchmarks/RESULTS.md, "The kinematic arm"). Not in the dynamic modes:
    # there it lifted the 3- and 4-link torque seeds tried, but a 2-link torque
    # seed that reaches 99 % without it learned to chatter on the goal's edge
    # and held none (RESULTS, "0.7.0").
    "kinematic": {"random_eps": 0.1},
}
"""DDPGConfig fields the plain command sets for one actuator mode, over AGENT_DEFAULTS and under any the user gives"""


ARM_AGENT_DEFAULTS: dict[tuple[str, str], dict] = {
    # The 4-link arms stop short of 90 % with a joint on its stop: the actor's gradient only moves
    # it near its own action, and the critic already values actions far from it more. Trained
    # toward the best of 8 uniform candidates the critic scores, each of seeds 0-2 held more
    # held-out goals at half the plain budget (300k) than the same seed without (AMX bf16, 0.11.0;
    # an fp32 torque seed 0 held 85.4 %): torque 90.8 / 88.0 / 89.0 % against 85.2 / 87.2 / 80.6,
    # kinematic 89.0 / 89.8 / 87.4 against 84.6 / 83.0 / 85.0, means as high as the defaults' at
    # 600k. At the 600k plain budget: torque 92.8 / 92.6 / 90.2 %, kinematic 87.2 / 90.4 / 88.8 %
    # (the old defaults: 91.8 / 91.2 / 83.6 and 86.4 / 90.0 / 86.8; benchmarks/RESULTS.md, "0.18.0").
    # At 5 links one seed went opposite ways at 800k (kinematic 81.2 -> 84.4 %, torque 85.8 -> 82.8 %;
    # RESULTS, "5 links with the option"): the 5-link arms take it with held exploring steps (below).
    ("four_link", "torque"): {"search_candidates": 8},
    # The kinematic arm's uniform exploring steps (random_eps) are held for zeta(2)-distributed
    # durations (random_repeat). Seeds 0-2 at the 600k plain budget: 90.2 / 91.8 / 91.2 % on 500 goals
    # against 87.2 / 90.4 / 88.8 % with the candidates alone (at 300k level: 88.4 / 87.4 / 88.8 against
    # 89.0 / 89.8 / 87.4). The goals gained start from uncurled poses; curled starts fail as often as
    # before (RESULTS, "0.20.0").
    ("four_link", "kinematic"): {"search_candidates": 8, "random_repeat": 2.0},
    # The 5-link kinematic arm with the 4-link kinematic arm's two: seeds 0-2 at the 800k plain budget
    # hold 86.8 / 85.0 / 82.4 % of 500 goals, mean 84.7, against 81.2 / 81.0 / 84.2 (mean 82.1) with
    # neither and 85.4 / 80.4 / 83.2 (83.0) with the held actions alone: the best three-seed mean
    # measured at 5 links, though seed 2 loses 1.8 points (RESULTS, "0.23.0"). Since 0.28.0 it explores
    # with OU noise: its action is the joint speed, so Gaussian noise is white in speed while a way
    # off a stop takes some 28 steps of one push; OU noise (theta 0.15) is correlated over about 7.
    # Seeds 0-2 at 800k: 85.2 / 88.8 / 88.6 %, mean 87.5 against 84.7, and 0.17-1.19 exits from a
    # reached goal per episode against 2.06-2.41 (fp32, AMD EPYC Zen 3; RESULTS, "0.27.0, fourth
    # session"). Still under 90 %. Since 0.30.0 it discounts by 0.95 (search margin 0.6, as the
    # returns are about twice as large) and trains 1.2M steps (DEFAULT_STEPS): on a quarter to
    # a third of its stuck goals the trap was worth more than the planned way out at gamma 0.9, and
    # on almost none at 0.95 (RESULTS, "0.28.0, sixth session"). Seeds 0-2 at 1.2M hold 89.6 / 93.2 /
    # 90.6 % of 500 goals, mean 91.1, IQM [89.6, 93.2] (800k: 88.8 / 88.6 / 88.2); the gamma 0.9
    # command to 1.2M: 87.8 / 90.4 / 87.8, mean 88.7 (RESULTS, "0.30.0").
    ("five_link", "kinematic"): {"search_candidates": 8, "random_repeat": 2.0, "noise": "ou",
                                 "gamma": 0.95, "search_margin": 0.6},
    # The 5-link torque arm with the 5-link kinematic arm's recipe, its uniform exploring steps
    # included (the dynamic modes have none by default): seeds 0-2 at the 800k plain budget hold
    # 88.8 / 92.8 / 88.6 % of 500 goals, mean 90.1, against 85.8 / 82.2 / 78.6 (mean 82.2) with
    # the mode's defaults, and fail 35-37 of the 164 folded starts with far goals where DLS IK fails
    # 47 (fp32, AMD EPYC Zen 3; benchmarks/RESULTS.md, "0.27.0"). The candidates alone cost seed 0
    # 3.0 points (above); the held steps alone gave seeds 0 and 1 82.4 and 87.4 % (RESULTS, "0.24.0").
    ("five_link", "torque"): {"search_candidates": 8, "random_eps": 0.1, "random_repeat": 2.0},
}
"""DDPGConfig fields the plain command sets for one (arm, mode), over MODE_AGENT_DEFAULTS and under any the user gives"""


def arm_name(model: str) -> str:
    """The name an arm's defaults are looked up by: a bundled name as given, a model file by its
    file name without the suffix (so a copy of four_link.xml gets the 4-link defaults)."""
    return Path(model).stem


def default_agent_config(mode: str, model: str | None = None, **overrides) -> DDPGConfig:
    """The agent config the plain command uses for `mode` and the arm `model` (a bundled name or a
    model file, read by its name as DEFAULT_STEPS is; None: no arm's own defaults), with
    `overrides` on top."""
    arm = arm_name(model) if model is not None else None
    return DDPGConfig(**{**AGENT_DEFAULTS, **MODE_AGENT_DEFAULTS.get(mode, {}),
                         **ARM_AGENT_DEFAULTS.get((arm, mode), {}), **overrides})


@dataclasses.dataclass
class TrainConfig:
    model: str = "two_link"
    """bundled arm name (two_link, three_link, ... eight_link) or path to an MJCF arm"""
    mode: str = "kinematic"
    """actuator mode: kinematic, position or torque"""
    goal_mode: str = "random"
    """goal sampling: random, fixed, square or moving"""
    total_steps: int | None = None
    """environment steps to train for (None: the default budget of this arm and mode)"""
    seed: int = 0
    """seeds the environment, the networks, the noise and the replay sampling"""
    out: str | None = None
    """run directory (None: runs/<model>-<mode>-<goal_mode>-s<seed>)"""
    eval_every: int | None = None
    """environment steps between held-out evaluations (None: a tenth of the budget, at least MIN_EVAL_EVERY)"""
    eval_episodes: int = 100
    """held-out goals per evaluation"""
    checkpoint_every: int = 10_000
    """environment steps between checkpoints (written at the next episode end)"""
    hold_steps: int = 50
    """the hold rule: terminate after hold_steps + 1 consecutive on-goal steps"""
    control_dt: float = 0.1
    """seconds per action"""
    curled_starts: float = 0.0
    """share of the training episodes that start curled, every limited joint bent the same way (the
    arm wound up, its finger near the base), where the learners fail most (benchmarks/RESULTS.md,
    "0.20.0"); the held-out evaluation keeps the uniform starts. 0: every start uniform"""
    num_envs: int = 16
    """arms stepped together (a vector env), each step one batched actor forward; 1: a single env"""
    device: str | None = None
    """torch device (None: cuda when available, else cpu)"""
    threads: int = 0
    """torch CPU threads of the learner's updates; 0: picked while training by timing them, one or
    torch's thread count (OMP_NUM_THREADS or the cores): all the cores are faster on an idle machine,
    one when another process is busy beside it (agents/threads.py); only where the CPU's matrix
    products agree on both counts (else one thread), so the count learns the same"""
    video: bool = False
    """write a short evaluation clip at each evaluation (needs off-screen OpenGL)"""

    def __post_init__(self):
        from arm_mj.env.models import MODES
        from arm_mj.env.task import GOAL_MODES, check_curled_starts

        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.goal_mode not in GOAL_MODES:
            raise ValueError(f"goal_mode must be one of {', '.join(GOAL_MODES)}, got {self.goal_mode!r}")
        for name, low in (("total_steps", 1), ("seed", 0), ("eval_every", 1), ("eval_episodes", 1),
                          ("checkpoint_every", 1), ("hold_steps", 0), ("num_envs", 1), ("threads", 0)):
            value = getattr(self, name)
            if value is None and name in ("total_steps", "eval_every"):
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be a whole number >= {low}, got {value!r}")
        check_curled_starts(self.curled_starts)
        if not (isinstance(self.control_dt, (int, float)) and math.isfinite(self.control_dt) and self.control_dt > 0):
            raise ValueError(f"control_dt must be a positive number of seconds, got {self.control_dt!r}")
        if self.device is not None:
            import torch

            try:
                torch.device(self.device)
            except RuntimeError:
                raise ValueError(f"device {self.device!r} is not a torch device: use cpu or cuda") from None

    def resolved(self) -> "TrainConfig":
        """Every None replaced by the default it stands for, and a model file given by a
        path made absolute, so that the run can be resumed and evaluated from anywhere."""
        from arm_mj.env.models import resolve_model_path

        model = self.model
        if Path(model).expanduser().is_file():
            model = str(resolve_model_path(model))
        arm = arm_name(model)
        steps = self.total_steps if self.total_steps is not None else DEFAULT_STEPS.get((arm, self.mode), 200_000)
        return dataclasses.replace(
            self,
            model=model,
            total_steps=steps,
            out=self.out or f"runs/{arm}-{self.mode}-{self.goal_mode}-s{self.seed}",
            eval_every=self.eval_every if self.eval_every is not None else max(steps // 10, MIN_EVAL_EVERY),
        )

    def env_kwargs(self) -> dict:
        """The Gymnasium env's keyword arguments this run is evaluated with (held out: uniform starts)."""
        return dict(goal_mode=self.goal_mode, hold_steps=self.hold_steps, control_dt=self.control_dt)

    def train_env_kwargs(self) -> dict:
        """The Gymnasium env's keyword arguments this run trains with: the evaluation's, and its starts."""
        return {**self.env_kwargs(), "curled_starts": self.curled_starts}
