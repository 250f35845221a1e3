"""The training run: DDPG on an arm, with held-out evaluation, metrics,
atomic checkpoints and exact resume. `python -m arm_mj.train` is its CLI."""

from __future__ import annotations

import collections
import csv
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from agents import DDPG, DDPGConfig, ReplayBuffer
from agents.loop import OffPolicyLoop
from agents.rng import set_rng_state
from arm_mj import checkpoint, evaluation
from arm_mj.gym_env import make_env
from arm_mj.models import load_arm

DEFAULT_STEPS = {
    ("two_link", "kinematic"): 80_000,
    ("two_link", "position"): 80_000,
    ("two_link", "torque"): 80_000,
    ("three_link", "kinematic"): 150_000,
    ("three_link", "position"): 250_000,
    ("three_link", "torque"): 250_000,
}
"""the budget the plain command trains for (benchmarks/RESULTS.md has what each reaches)"""

MIN_EVAL_EVERY = 5_000
"""floor on the default evaluation interval: one held-out evaluation costs up to
100 x 200 greedy steps, so a tenth of a tiny budget would spend the run evaluating"""

MODE_AGENT_DEFAULTS: dict[str, dict] = {
    # The kinematic arm's action is a joint displacement. An actor that keeps
    # chasing a flat critic on the goal chatters off it: its rate decays to the
    # DDPG paper's 1e-4. A policy pressing a folded joint on its stop never sees
    # what unfolding does, as Gaussian noise around a saturated action stays on
    # that side: one exploring step in ten is uniform (benchmarks/RESULTS.md,
    # "The kinematic arm").
    "kinematic": {"actor_lr_final": 1e-4, "actor_lr_decay_updates": 60_000, "random_eps": 0.1},
}
"""DDPGConfig fields the plain command sets per actuator mode, under any the user gives"""


def default_agent_config(mode: str, **overrides) -> DDPGConfig:
    """The agent config the plain command uses for `mode`, with `overrides` on top."""
    return DDPGConfig(**{**MODE_AGENT_DEFAULTS.get(mode, {}), **overrides})

EPISODE_FIELDS = ("episode", "step", "length", "return", "reward_per_step", "success", "final_distance")
EVAL_FIELDS = ("step", "success_rate", "median_steps_to_success", "mean_final_distance", "mean_return", "wall_time_s")


@dataclasses.dataclass
class TrainConfig:
    model: str = "two_link"
    """bundled arm name (two_link, three_link) or path to an MJCF arm"""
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
    device: str | None = None
    """torch device (None: cuda when available, else cpu)"""
    video: bool = False
    """write a short evaluation clip at each evaluation (needs off-screen OpenGL)"""

    def resolved(self) -> "TrainConfig":
        arm = Path(self.model).stem
        steps = self.total_steps or DEFAULT_STEPS.get((arm, self.mode), 200_000)
        return dataclasses.replace(
            self,
            total_steps=steps,
            out=self.out or f"runs/{arm}-{self.mode}-{self.goal_mode}-s{self.seed}",
            eval_every=self.eval_every or max(steps // 10, MIN_EVAL_EVERY),
        )


def _env_kwargs(cfg: TrainConfig) -> dict:
    return dict(goal_mode=cfg.goal_mode, hold_steps=cfg.hold_steps, control_dt=cfg.control_dt)


class _Csv:
    """Append rows to a CSV, keeping only rows at or before `keep_until` of an earlier run."""

    def __init__(self, path: Path, fields, keep_until: int | None):
        self.path, self.fields = path, fields
        rows = []
        if keep_until is not None and path.exists():
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) <= keep_until]
        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fields)
            writer.writeheader()
            writer.writerows(rows)
        self.rows = rows

    def append(self, row: dict) -> None:
        self.rows.append(row)
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.fields).writerow(row)


def train(cfg: TrainConfig, agent_cfg: DDPGConfig, resume: str | None = None, progress: bool = True) -> dict:
    """Train, evaluate and checkpoint; returns the summary also written to summary.json."""
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    state = None
    if resume is not None:
        state = checkpoint.load(resume)
        cfg = TrainConfig(**{**state["train_config"], "out": str(Path(resume if Path(resume).is_dir() else Path(resume).parent))})
        agent_cfg = DDPGConfig.from_dict(state["agent"]["config"])
    cfg = cfg.resolved()
    run_dir = Path(cfg.out)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(
        json.dumps({"train": dataclasses.asdict(cfg), "agent": agent_cfg.to_dict()}, indent=2) + "\n"
    )

    env = make_env(cfg.model, cfg.mode, **_env_kwargs(cfg))
    eval_env = make_env(cfg.model, cfg.mode, **_env_kwargs(cfg))
    obs_dim, act_space = env.observation_space.shape[0], env.action_space
    agent = DDPG(obs_dim, act_space.low, act_space.high, agent_cfg, device=cfg.device, seed=cfg.seed)
    buffer = ReplayBuffer(min(agent_cfg.buffer_size, cfg.total_steps), obs_dim, act_space.shape[0], seed=cfg.seed + 1)

    step, episode, wall_before = 0, 0, 0.0
    recent = collections.deque(maxlen=20)  # (return, success) of the last episodes, for the progress bar
    if state is not None:
        agent.load_state_dict(state["agent"])
        buffer.load_state_dict(state["buffer"])
        step, episode, wall_before = state["step"], state["episode"], state["wall_time_s"]
        recent.extend(tuple(r) for r in state["recent"])
    episodes_csv = _Csv(run_dir / "episodes.csv", EPISODE_FIELDS, step if state else None)
    eval_csv = _Csv(run_dir / "eval.csv", EVAL_FIELDS, step if state else None)
    writer = SummaryWriter(str(run_dir / "tb"), purge_step=step if state else None)

    loop = OffPolicyLoop(env, agent, buffer, seed=cfg.seed)
    if state is not None:
        # Checkpoints are taken at episode ends, so the run continues with a fresh
        # episode drawn from the environment's generator as it was then.
        if state["env_rng"] is not None:
            set_rng_state(env.unwrapped.np_random, state["env_rng"])
        loop.restart_episode()
        loop.steps = step
    ep_return, ep_length = 0.0, 0
    next_eval = (step // cfg.eval_every + 1) * cfg.eval_every
    next_checkpoint = (step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    started = time.perf_counter()
    wall = lambda: wall_before + time.perf_counter() - started  # noqa: E731

    def save_checkpoint():
        checkpoint.save(
            {
                "train_config": dataclasses.asdict(cfg),
                "agent": agent.state_dict(),
                "buffer": buffer.state_dict(),
                "env_rng": loop.rng_state_at_episode_start,
                "step": step,
                "episode": episode,
                "wall_time_s": wall(),
                "recent": [list(r) for r in recent],
                "obs_dim": obs_dim,
                "act_dim": act_space.shape[0],
            },
            run_dir / "checkpoint.pt",
        )

    def run_evaluation():
        policy = lambda o: agent.act(o, explore=False)  # noqa: E731
        summary, _ = evaluation.evaluate(eval_env, policy, cfg.eval_episodes)
        row = {"step": step, "wall_time_s": round(wall(), 1), **{k: summary[k] for k in EVAL_FIELDS if k in summary}}
        eval_csv.append(row)
        writer.add_scalar("eval/success_rate", summary["success_rate"], step)
        writer.add_scalar("eval/mean_final_distance", summary["mean_final_distance"], step)
        if cfg.video:
            from arm_mj import video

            video.write_policy_video(eval_env, policy, run_dir / "videos" / f"eval_{step:08d}.mp4", episodes=2)
        return summary

    bar = tqdm(total=cfg.total_steps, initial=step, disable=not progress, unit="step", dynamic_ncols=True)
    last_eval = None
    while step < cfg.total_steps:
        result = loop.step()
        step = loop.steps
        ep_return += result.reward
        ep_length += 1
        if result.losses is not None and step % 1000 == 0:
            for name, value in result.losses.items():
                writer.add_scalar(f"train/{name}", value, step)

        if result.episode_over:
            episode += 1
            success = bool(result.info["is_success"])
            recent.append((ep_return, success))
            episodes_csv.append(
                {
                    "episode": episode, "step": step, "length": ep_length, "return": round(ep_return, 4),
                    "reward_per_step": round(ep_return / ep_length, 5), "success": int(success),
                    "final_distance": round(float(result.info["distance"]), 5),
                }
            )
            writer.add_scalar("train/episode_return", ep_return, step)
            writer.add_scalar("train/episode_length", ep_length, step)
            bar.set_postfix(
                success=f"{np.mean([s for _, s in recent]):.0%}",
                ret=f"{np.mean([r for r, _ in recent]):.1f}",
                eval="-" if last_eval is None else f"{last_eval['success_rate']:.0%}",
                refresh=False,
            )
            ep_return, ep_length = 0.0, 0

        if step >= next_eval or step == cfg.total_steps:
            last_eval = run_evaluation()
            next_eval = (step // cfg.eval_every + 1) * cfg.eval_every
        # Only at an episode end, and after this step's evaluation, so that a resume
        # repeats exactly what an uninterrupted run would have done next.
        if ep_length == 0 and step >= next_checkpoint:
            save_checkpoint()
            next_checkpoint = (step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
        bar.update(1)
    bar.close()
    save_checkpoint()
    writer.close()

    summary = _summary(cfg, agent_cfg, eval_csv.rows, wall(), step)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    from arm_mj import plots

    summary["plots"] = [str(p) for p in plots.plot_run(run_dir)]
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    env.close()
    eval_env.close()
    return summary


def _summary(cfg: TrainConfig, agent_cfg: DDPGConfig, eval_rows: list[dict], wall_time: float, steps: int) -> dict:
    rates = [(int(r["step"]), float(r["success_rate"])) for r in eval_rows]
    first_80 = next((s for s, rate in rates if rate >= 0.8), None)
    final = eval_rows[-1] if eval_rows else {}
    return {
        "model": load_arm(cfg.model, cfg.mode).name,
        "mode": cfg.mode,
        "goal_mode": cfg.goal_mode,
        "seed": cfg.seed,
        "total_steps": steps,
        "wall_time_s": round(wall_time, 1),
        "steps_per_s": round(steps / wall_time, 1) if wall_time > 0 else None,
        "final_eval": {k: (float(v) if v not in ("", None) else None) for k, v in final.items()},
        "best_success_rate": max((rate for _, rate in rates), default=None),
        "steps_to_80pct_success": first_80,
        "checkpoint": str(Path(cfg.out) / "checkpoint.pt"),
        "config": {"train": dataclasses.asdict(cfg), "agent": agent_cfg.to_dict()},
    }
