"""Training DDPG on an arm: the one loop (arm_mj.run.loop) with the arm's env
and its held-out evaluation, then summary.json and the plots.
`python -m arm_mj.train` is its CLI."""

from __future__ import annotations

import dataclasses
import functools
import sys
from pathlib import Path

from agents import DDPGConfig
from agents.ddpg import precision_name, resolve_device, uses_bf16
from agents.threads import ThreadTuner, counts_agree, layer_widths
from arm_mj.env.gym_env import make_env, make_vector_env
from arm_mj.env.models import load_arm
from arm_mj.run import checkpoint, plots
from arm_mj.run.config import TrainConfig
from arm_mj.run.heldout import HeldOutEvaluator
from arm_mj.run.policy import check_same_model, train_config
from arm_mj.run.loop import RunMismatchError, RunResult, RunSpec, Schedule, train_agent

RESUMABLE_FIELDS = ("out", "total_steps", "device", "threads", "eval_every", "checkpoint_every", "video")
"""TrainConfig fields a resumed run may change (out: the run directory, wherever it now is);
the others define the run"""

IDENTITY = (*(f.name for f in dataclasses.fields(TrainConfig) if f.name not in RESUMABLE_FIELDS), "model_fingerprint")
"""what names a run: a resume refuses a checkpoint or config.json that disagree on any of these"""


class VideoEvaluator(HeldOutEvaluator):
    """The held-out evaluation, and a short clip of the greedy policy into videos/ after each one."""

    def __init__(self, env, episodes: int, video_dir: Path, make_env=None, goal_set: str = "validation"):
        super().__init__(env, episodes, make_env, goal_set=goal_set)
        self.video_dir = video_dir

    def __call__(self, policy, step: int) -> dict:
        from arm_mj.render.recording import write_policy_video

        summary = super().__call__(policy, step)
        write_policy_video(self.env, policy, self.video_dir / f"eval_{step:08d}.mp4", seed=self.seed)
        return summary


def transitions(cfg: TrainConfig) -> int:
    """Transitions a run collects: its budget, rounded up to whole steps of all its arms."""
    return -(-cfg.total_steps // cfg.num_envs) * cfg.num_envs


def resume_config(run_dir: str | Path, changes: dict) -> tuple[TrainConfig, DDPGConfig]:
    """The configs of the run in `run_dir`, with `changes` (TrainConfig fields) applied
    where a resumed run may change them; any other change is a RunMismatchError."""
    state = checkpoint.load(run_dir)
    saved = train_config(state, f"the run in {run_dir}")
    check_same_model(state, saved, f"the run in {run_dir}")
    refused = sorted(k for k, v in changes.items() if k not in RESUMABLE_FIELDS and getattr(saved, k) != v)
    if refused:
        raise RunMismatchError(
            f"--resume continues the run in {run_dir} as it was defined; it cannot change "
            f"{', '.join(refused)}: start a new run with a fresh --out instead")
    allowed = {k: v for k, v in changes.items() if k in RESUMABLE_FIELDS}
    return dataclasses.replace(saved, **allowed), DDPGConfig.from_dict(state["agent"]["config"])


def check_device(device: str | None) -> None:
    """Refuse a torch device that this machine cannot train on: only cpu and cuda are supported."""
    import torch

    if device is None:
        return
    where = torch.device(device)
    if where.type not in ("cpu", "cuda"):
        raise ValueError(f"device {device!r}: arm_mj trains on cpu or cuda, not {where.type}; pass --device cpu "
                         f"or --device cuda")
    if where.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r}: torch sees no CUDA device here; pass --device cpu")
    if where.type == "cuda" and where.index is not None and where.index >= torch.cuda.device_count():
        raise ValueError(f"device {device!r}: torch sees {torch.cuda.device_count()} CUDA device(s) here; "
                         f"pass --device cuda")


def _thread_tuner(agent_cfg: DDPGConfig, env) -> ThreadTuner | None:
    """The tuner of a CPU run's thread count, or None where the count would change what is
    learned: the run then stays on one thread, whose curve is the one any one-thread run of the
    seed gives (agents/threads.py)."""
    import torch

    threads = torch.get_num_threads()
    chains = layer_widths(agent_cfg, env.observation_space.shape[0], env.action_space.shape[0])
    bf16 = uses_bf16(agent_cfg, torch.device("cpu"))
    if threads > 1 and not counts_agree(threads, agent_cfg.batch_size, chains, bf16=bf16):
        torch.set_num_threads(1)
        # MKL's switch reaches its own fp32 products, not oneDNN's bf16 ones.
        fix = ("MKL_CBWR=AUTO,STRICT (set before the process starts) makes them agree on another curve, "
               if not bf16 else "")
        print(f"note: this CPU's {precision_name(bf16)} matrix products round differently on 1 and {threads} "
              f"threads for these networks, so the learner stays on one thread to keep the seed's curve; "
              f"{fix}--threads N fixes a count (agents/threads.py)", file=sys.stderr)
        return None
    return ThreadTuner(threads)


def train(cfg: TrainConfig, agent_cfg: DDPGConfig, resume: bool = False, progress: bool = True) -> dict:
    """Train, evaluate and checkpoint into cfg.out; returns the summary also written to summary.json."""
    cfg = cfg.resolved()
    run_dir = Path(cfg.out)
    import torch

    check_device(cfg.device)
    arm = load_arm(cfg.model, cfg.mode)
    threads_before = torch.get_num_threads()
    tuner = None
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    make_single_env = functools.partial(make_env, cfg.model, cfg.mode, **cfg.env_kwargs())
    eval_env = make_single_env()
    if not cfg.threads and resolve_device(cfg.device).type == "cpu":
        tuner = _thread_tuner(agent_cfg, eval_env)
    if cfg.num_envs == 1:
        env_factory = functools.partial(make_env, cfg.model, cfg.mode, **cfg.train_env_kwargs())
    else:
        env_factory = functools.partial(make_vector_env, cfg.model, cfg.mode, cfg.num_envs, **cfg.train_env_kwargs())
    evaluator = (VideoEvaluator(eval_env, cfg.eval_episodes, run_dir / "videos", make_single_env) if cfg.video
                 else HeldOutEvaluator(eval_env, cfg.eval_episodes, make_single_env, goal_set="validation"))
    try:
        result = train_agent(RunSpec(
            env_factory, agent_cfg, evaluator, run_dir,
            Schedule.every(cfg.total_steps, cfg.eval_every, cfg.checkpoint_every),
            seed=cfg.seed, device=cfg.device, resume=resume, run_config=dataclasses.asdict(cfg),
            metadata={"model_path": arm.source, "model_fingerprint": arm.fingerprint()}, identity=IDENTITY,
            buffer_capacity=min(agent_cfg.buffer_size, transitions(cfg)), progress=progress, thread_tuner=tuner,
            relabel=eval_env.unwrapped.task.relabel,
        ))
    finally:
        torch.set_num_threads(threads_before)  # as the caller had it, whatever the run chose
    summary = summarize_run(cfg, agent_cfg, result)
    summary["plots"] = [str(p) for p in plots.plot_run(run_dir)]
    checkpoint.write_json(run_dir / "summary.json", summary)
    return summary


def summarize_run(cfg: TrainConfig, agent_cfg: DDPGConfig, result: RunResult) -> dict:
    rates = [(int(r["step"]), float(r["success_rate"])) for r in result.eval_rows]
    first_80 = next((s for s, rate in rates if rate >= 0.8), None)
    final = result.eval_rows[-1] if result.eval_rows else {}
    wall = result.wall_time_s
    return {
        "model": load_arm(cfg.model, cfg.mode).name,
        "mode": cfg.mode,
        "goal_mode": cfg.goal_mode,
        "seed": cfg.seed,
        "total_steps": result.steps,
        "wall_time_s": round(wall, 1),
        "steps_per_s": round(result.steps / wall, 1) if wall > 0 else None,
        "final_eval": {k: (float(v) if v not in ("", None) else None) for k, v in final.items()},
        "best_success_rate": max((rate for _, rate in rates), default=None),
        "steps_to_80pct_success": first_80,
        "update_threads": {str(k): v for k, v in result.update_threads.items()},
        "bf16": result.bf16,
        "machine": result.machine,
        "checkpoint": str(Path(cfg.out) / "checkpoint.pt"),
        "config": {"train": dataclasses.asdict(cfg), "agent": agent_cfg.to_dict()},
    }
