"""The one training loop: act, store, learn; evaluate on a schedule; checkpoint
atomically at episode ends; resume exactly.

Every script that trains (the train CLI, the sweeps, the dm_control bridge,
the speed benchmark) calls `train_agent` with an env factory and an evaluator;
only those two differ between them.
"""

from __future__ import annotations

import collections
import contextlib
import csv
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Callable, Protocol

import gymnasium as gym
import numpy as np

from agents import DDPG, DDPGConfig, ReplayBuffer
from agents.buffer import ReplayBatch
from agents.ddpg import precision_name
from agents.rng import get_rng_state, set_rng_state
from agents.threads import ThreadTuner
from arm_mj.run import checkpoint, machine
from arm_mj.run.policy import GreedyPolicy
from arm_mj.run.rundir import RunLock, check_fresh

EPISODE_FIELDS = ("episode", "step", "length", "return", "reward_per_step", "success", "final_distance")


class Evaluator(Protocol):
    """Scores a greedy policy; what it returns under `fields` goes to eval.csv."""

    fields: tuple[str, ...]

    def __call__(self, policy: Callable[[np.ndarray], np.ndarray], step: int) -> dict: ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...

    def close(self) -> None: ...


class RunMismatchError(ValueError):
    """A run directory holds a run that this call cannot continue."""


@dataclasses.dataclass(frozen=True)
class Schedule:
    total_steps: int
    """environment steps to train for"""
    eval_steps: tuple[int, ...]
    """the evaluator runs once the step count reaches each of these"""
    checkpoint_every: int
    """environment steps between checkpoints (each written at the next episode end)"""

    @classmethod
    def every(cls, total_steps: int, eval_every: int, checkpoint_every: int) -> "Schedule":
        """Evaluate every `eval_every` steps and at the end."""
        return cls(total_steps, tuple(range(eval_every, total_steps, eval_every)) + (total_steps,), checkpoint_every)


@dataclasses.dataclass
class RunResult:
    steps: int
    episodes: int
    eval_rows: list[dict]
    wall_time_s: float
    """the whole run, evaluations included, summed over resumes"""
    learning_time_s: float
    """time in steps that updated the agent, evaluations excluded, summed over resumes"""
    eval_time_s: float
    """time in evaluations, summed over resumes"""
    update_threads: dict[int, int] = dataclasses.field(default_factory=dict)
    """updates run on each torch thread count, this call's (a resume's own); empty when no tuner picked them"""
    bf16: bool = False
    """whether this call's updates ran under bf16 autocast (the config's choice, or the device's where it is None)"""
    machine: dict = dataclasses.field(default_factory=dict)
    """where this call computed (arm_mj.run.machine.describe): device, CPU or GPU, library versions"""


class Collector:
    """Steps one env and stores its transitions: uniform random actions before
    `learning_starts`, then the agent's noisy ones.

    Counts transitions, so a batch of envs can stand in for the one env; keeps
    the state of the env's generator before each episode's reset, the point
    from which a resumed run replays that episode.
    """

    num_envs = 1

    def __init__(self, env, agent: DDPG, buffer: ReplayBuffer, seed: int | None):
        self.env, self.agent, self.buffer = env, agent, buffer
        self.rng_state_at_episode_start = None
        self.obs, _ = env.reset(seed=seed)
        agent.reset_noise()
        self.episode_return, self.episode_length = 0.0, 0

    def restart_episode(self) -> None:
        """Begin a new episode from the env's generator as it is now (after restoring it on resume)."""
        self.obs, _ = self.env.reset()
        self.agent.reset_noise()
        self.episode_return, self.episode_length = 0.0, 0

    @property
    def between_episodes(self) -> bool:
        """No episode is under way: a checkpoint taken now resumes exactly."""
        return self.episode_length == 0

    def collect(self, random_actions: bool) -> list[tuple[int, float, dict]]:
        """One step of every env; returns (length, return, last info) of each episode that ended."""
        agent = self.agent
        action = agent.random_action() if random_actions else agent.act(self.obs, explore=True)
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        self.buffer.add(self.obs, action, reward, next_obs, terminated, truncated)
        self.obs = next_obs
        self.episode_return += float(reward)
        self.episode_length += 1
        if not (terminated or truncated):
            return []
        finished = [(self.episode_length, self.episode_return, info)]
        self.rng_state_at_episode_start = get_rng_state(self.env.unwrapped.np_random)
        self.restart_episode()
        return finished


class VectorCollector:
    """Steps a Gymnasium vector env of N envs (autoreset in the same step) and stores
    N transitions per step, with one batched actor forward for all of them.

    The next observation stored for an episode that ended is the true final one
    (`infos["final_obs"]`), so a truncated episode bootstraps from where it stopped.
    """

    def __init__(self, envs, agent: DDPG, buffer: ReplayBuffer, seed: int | None):
        self.envs, self.agent, self.buffer = envs, agent, buffer
        self.num_envs = envs.num_envs
        self.obs, _ = envs.reset(seed=seed)
        agent.reset_noise()
        self.returns = np.zeros(self.num_envs)
        self.lengths = np.zeros(self.num_envs, dtype=int)

    @property
    def between_episodes(self) -> bool:
        """Episodes are always under way in some env: the checkpoint holds the envs' state instead."""
        return True

    def state_dict(self) -> dict:
        return {"envs": self.envs.state_dict(), "obs": self.obs.tolist(), "returns": self.returns.tolist(),
                "lengths": self.lengths.tolist()}

    def load_state_dict(self, state: dict) -> None:
        self.envs.load_state_dict(state["envs"])
        self.obs = np.asarray(state["obs"], dtype=self.obs.dtype)
        self.returns = np.asarray(state["returns"], dtype=float)
        self.lengths = np.asarray(state["lengths"], dtype=int)

    def collect(self, random_actions: bool) -> list[tuple[int, float, dict]]:
        agent = self.agent
        n = self.num_envs
        actions = agent.random_actions(n) if random_actions else agent.act_batch(self.obs, explore=True)
        next_obs, rewards, terminated, truncated, infos = self.envs.step(actions)
        done = np.logical_or(terminated, truncated)
        stored_next = next_obs
        ended = np.flatnonzero(done)
        if ended.size:
            stored_next = next_obs.copy()
            for i in ended:
                stored_next[i] = infos["final_obs"][i]
        self.buffer.add_batch(self.obs, actions, rewards, stored_next, terminated, truncated)
        self.obs = next_obs
        self.returns += rewards
        self.lengths += 1
        finished = []
        if ended.size:
            final_info = infos["final_info"]
            for i in ended:
                info = {k: v[i] for k, v in final_info.items() if not k.startswith("_") and final_info.get(f"_{k}", done)[i]}
                finished.append((int(self.lengths[i]), float(self.returns[i]), info))
            self.returns[ended] = 0.0
            self.lengths[ended] = 0
            agent.reset_noise(ended)
        return finished


class CsvLog:
    """Rows appended to a CSV; on resume, only the rows at or before the checkpoint's step are kept."""

    def __init__(self, path: Path, fields, keep_until: int | None):
        self.path, self.fields = path, fields
        rows = []
        if keep_until is not None and path.exists():
            with path.open(newline="") as f:
                rows = [r for r in csv.DictReader(f) if _whole(r, fields) and int(r["step"]) <= keep_until]
        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fields)
            writer.writeheader()
            writer.writerows(rows)
        self.rows = rows

    def append(self, row: dict) -> None:
        self.rows.append(row)
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.fields).writerow(row)


def _whole(row: dict, fields) -> bool:
    """A complete row: a kill while appending can leave the last row torn."""
    return None not in row and all(row.get(k) is not None for k in fields) and row["step"].isdigit()


def config_changes(a: dict | None, b: dict) -> list[str]:
    """Keys of two agent configs whose values differ once both are as JSON stores them (tuples
    read back as lists); none when `a` is None (a record written before configs were stored).

    A DDPGConfig field missing from the stored `a` was added after it was written; it counts as
    what the learner that wrote it did (DDPGConfig.as_written)."""
    if a is None:
        return []
    a = DDPGConfig.as_written(a)
    a, b = json.loads(json.dumps(a)), json.loads(json.dumps(b))
    return sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))


def sample_batch(buffer: ReplayBuffer, cfg: DDPGConfig, relabel: Callable | None) -> ReplayBatch:
    """One update's batch; with her_fraction, that share of its rows takes a hindsight goal."""
    if cfg.her_fraction == 0:
        return buffer.sample(cfg.batch_size, cfg.n_step, cfg.gamma)
    rows = buffer.sample_rows(cfg.batch_size)
    batch = buffer.sample(cfg.batch_size, rows=rows)
    pick = np.flatnonzero(buffer.rng.random(len(rows)) < cfg.her_fraction)
    achieved = buffer.next_obs[buffer.future_rows(rows[pick], cfg.her_horizon)]
    obs, next_obs, rewards = relabel(batch.obs[pick], batch.next_obs[pick], achieved)
    batch.obs[pick], batch.next_obs[pick], batch.rewards[pick] = obs, next_obs, rewards
    batch.terminated[pick] = False  # the hold rule counts the episode's own goal, not this one
    return batch


def train_agent(
    make_env: Callable[[], object],
    agent_cfg: DDPGConfig,
    evaluator: Evaluator,
    out: str | Path,
    schedule: Schedule,
    *,
    seed: int,
    seed_env_reset: bool = True,
    device: str | None = None,
    resume: bool = False,
    run_config: dict | None = None,
    metadata: dict | None = None,
    buffer_capacity: int | None = None,
    progress: bool = True,
    on_evaluation: Callable[[int, dict, float], bool | None] | None = None,
    thread_tuner: ThreadTuner | None = None,
    relabel: Callable | None = None,
) -> RunResult:
    """Train DDPG on `make_env()` under `schedule`, writing into `out`.

    Writes episodes.csv, eval.csv (step, wall time and the evaluator's fields),
    TensorBoard scalars in tb/ and checkpoint.pt (atomically, at episode ends).
    With `resume`, continues from out/checkpoint.pt exactly as an uninterrupted
    run would have gone on; the checkpoint's agent config must equal `agent_cfg`.
    `run_config` and `metadata` (JSON-able) are stored in the checkpoint for whoever
    loads it; `metadata` says what the run was trained on (e.g. a model's fingerprint).
    `on_evaluation(step, summary, train_time_s)` is called after each evaluation
    (train_time_s: the run's time so far, evaluations excluded); a true return
    ends the run there.
    `thread_tuner` times the updates and picks torch's thread count for them (None: leave
    it as it is); the caller gives one only where any count gives the same numbers
    (agents.threads.counts_agree).
    `relabel(obs, next_obs, achieved) -> (obs, next_obs, rewards)`: the task's hindsight goals, which
    `agent_cfg.her_fraction` needs (arm_mj.env.task.ArmTask.relabel).
    `seed_env_reset`: the training env's first reset is reset(seed=seed); False
    keeps the env's own seeding (a dm_control task is seeded at construction).
    A new run refuses a directory that holds one; one process at a time holds
    the directory (RunDirectoryError).
    """
    out = Path(out)
    if not resume:
        check_fresh(out)
    with RunLock(out):
        return _train_locked(make_env, agent_cfg, evaluator, out, schedule, seed=seed, seed_env_reset=seed_env_reset,
                             device=device, resume=resume, run_config=run_config, metadata=metadata,
                             buffer_capacity=buffer_capacity,
                             progress=progress, on_evaluation=on_evaluation, thread_tuner=thread_tuner,
                             relabel=relabel)


def _train_locked(make_env, agent_cfg, evaluator, out, schedule, *, seed, seed_env_reset, device, resume, run_config,
                  metadata, buffer_capacity, progress, on_evaluation, thread_tuner, relabel) -> RunResult:
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    if agent_cfg.her_fraction > 0 and relabel is None:
        raise ValueError("her_fraction needs a goal relabeler for this env (the arm_mj task's); this one has none: "
                         "leave her_fraction at 0")
    state = checkpoint.load(out) if resume else None
    if state is not None:
        changed = config_changes(state["agent"]["config"], agent_cfg.to_dict())
        if changed:
            raise RunMismatchError(
                f"{out} holds a run trained with another agent config (differs in {', '.join(changed)}); "
                f"resuming it would mix two learners: give this run its own directory")
        if state["step"] > schedule.total_steps:
            raise RunMismatchError(
                f"{out} has already trained {state['step']:,} steps, more than the {schedule.total_steps:,} asked "
                f"for: ask for at least {state['step']:,} steps to extend it")
    checkpoint.write_json(out / "config.json", {"run": run_config or {}, "agent": agent_cfg.to_dict()})

    env = make_env()
    vector = isinstance(env, gym.vector.VectorEnv)
    obs_space = env.single_observation_space if vector else env.observation_space
    act_space = env.single_action_space if vector else env.action_space
    obs_dim = obs_space.shape[0]
    agent = DDPG(obs_dim, act_space.low, act_space.high, agent_cfg, device=device, seed=seed)
    here = machine.describe(agent.device)
    capacity = buffer_capacity or agent_cfg.buffer_size
    buffer = ReplayBuffer(capacity, obs_dim, act_space.shape[0], seed=seed + 1, stride=env.num_envs if vector else 1)

    step, episode, wall_before, learning_before, eval_before = 0, 0, 0.0, 0.0, 0.0
    update_credit = 0.0  # updates owed: updates_per_step per transition, paid in whole updates
    recent = collections.deque(maxlen=20)  # (return, success) of the last episodes, for the progress bar
    if state is not None:
        buffer.load_state_dict(state["buffer"])
        evaluator.load_state_dict(state.get("evaluator", {}))
        step, episode, wall_before = state["step"], state["episode"], state["wall_time_s"]
        learning_before = state.get("learning_time_s", 0.0)
        update_credit = state.get("update_credit", 0.0)
        eval_before = state.get("eval_time_s", 0.0)
        recent.extend(tuple(r) for r in state["recent"])
        trained_bf16 = state.get("bf16")
        if trained_bf16 is not None and trained_bf16 != agent.bf16:
            # bf16 follows the device when the config leaves it open, and a resume may
            # change the device: say so, since the curve then leaves the uninterrupted one.
            print(f"note: {out} trained its updates in {precision_name(trained_bf16)} and resumes them in "
                  f"{precision_name(agent.bf16)} on this {agent.device.type} (bf16 runs where it has bf16 matrix "
                  f"units), so from step {step:,} its curve differs from an uninterrupted run's; a fresh run "
                  f"with the agent's bf16 set (the train CLI's --bf16 / --no-bf16) keeps one precision",
                  file=sys.stderr)
        moved = machine.differences(state.get("machine"), here)
        if moved:
            trained_on = state["machine"]
            # Only a note: success rates carry over between machines, the exact curve does not.
            print(f"note: {out} trained on another machine ({', '.join(f'{k} {trained_on.get(k)} -> {here.get(k)}' for k in moved)}), "
                  f"whose kernels may round differently, so from step {step:,} its curve can differ from an "
                  f"uninterrupted run's there (arm_mj/run/machine.py)", file=sys.stderr)
    episodes_csv = CsvLog(out / "episodes.csv", EPISODE_FIELDS, step if state else None)
    eval_csv = CsvLog(out / "eval.csv", ("step", *evaluator.fields, "wall_time_s"), step if state else None)
    writer = SummaryWriter(str(out / "tb"), purge_step=step if state else None)

    collector = (VectorCollector if vector else Collector)(env, agent, buffer, seed=seed if seed_env_reset else None)
    if state is not None:
        # After the collector, whose first reset starts every env's exploration afresh: a vector
        # run's checkpoint is taken mid-episode, and its OU noise and held uniform actions resume as
        # they were.
        agent.load_state_dict(state["agent"])
    if state is not None and vector:
        collector.load_state_dict(state["collector"])
    elif state is not None:
        # Checkpoints are taken at episode ends, so the run continues with a fresh
        # episode drawn from the environment's generator as it was then.
        if state["env_rng"] is not None:
            set_rng_state(env.unwrapped.np_random, state["env_rng"])
        collector.restart_episode()
    pending_evals = [s for s in schedule.eval_steps if s > step]
    next_checkpoint = (step // schedule.checkpoint_every + 1) * schedule.checkpoint_every
    started = time.perf_counter()
    learning_time, eval_time = learning_before, eval_before

    def wall() -> float:
        return wall_before + time.perf_counter() - started

    def save_checkpoint() -> None:
        checkpoint.save(
            {
                "run_config": run_config or {},
                "metadata": metadata or {},
                "agent": agent.state_dict(),
                "buffer": buffer.state_dict(),
                "evaluator": evaluator.state_dict(),
                "env_rng": None if vector else collector.rng_state_at_episode_start,
                "collector": collector.state_dict() if vector else None,
                "step": step,
                "episode": episode,
                "wall_time_s": wall(),
                "learning_time_s": learning_time,
                "eval_time_s": eval_time,
                "update_credit": update_credit,
                "recent": [list(r) for r in recent],
                "obs_dim": obs_dim,
                "act_dim": act_space.shape[0],
                "bf16": agent.bf16,
                "machine": here,
            },
            out / "checkpoint.pt",
        )

    def run_evaluation() -> tuple[dict, bool]:
        nonlocal eval_time
        eval_started = time.perf_counter()
        summary = evaluator(GreedyPolicy(agent), step)
        eval_time += time.perf_counter() - eval_started
        row = {"step": step, **{k: summary.get(k) for k in evaluator.fields}, "wall_time_s": round(wall(), 1)}
        eval_csv.append(row)
        for name in evaluator.fields:
            if isinstance(summary.get(name), (int, float)):
                writer.add_scalar(f"eval/{name}", summary[name], step)
        stop = bool(on_evaluation(step, summary, wall() - eval_time)) if on_evaluation is not None else False
        return summary, stop

    cfg = agent_cfg
    timed_update = thread_tuner if thread_tuner is not None else contextlib.nullcontext()
    bar = tqdm(total=schedule.total_steps, initial=step, disable=not progress, unit="step", dynamic_ncols=True)
    last_eval = None
    while step < schedule.total_steps:
        learning = step >= cfg.learning_starts
        step_started = time.perf_counter()
        finished = collector.collect(random_actions=not learning)
        step += collector.num_envs
        losses = None
        if step >= cfg.learning_starts:
            update_credit += cfg.updates_per_step * collector.num_envs
            while update_credit >= 1.0:
                batch = sample_batch(buffer, cfg, relabel)
                with timed_update:
                    losses = agent.update(batch)
                update_credit -= 1.0
        if learning:
            learning_time += time.perf_counter() - step_started
        if losses is not None and step % 1000 < collector.num_envs:
            for name, value in losses.items():
                writer.add_scalar(f"train/{name}", value, step)

        for length, ep_return, info in finished:
            episode += 1
            success = info.get("is_success")
            if success is not None:
                recent.append((ep_return, bool(success)))
            episodes_csv.append(
                {
                    "episode": episode, "step": step, "length": length, "return": round(ep_return, 4),
                    "reward_per_step": round(ep_return / length, 5),
                    "success": "" if success is None else int(bool(success)),
                    "final_distance": round(float(info["distance"]), 5) if "distance" in info else "",
                }
            )
            writer.add_scalar("train/episode_return", ep_return, step)
            writer.add_scalar("train/episode_length", length, step)
            if recent:
                bar.set_postfix(
                    success=f"{np.mean([s for _, s in recent]):.0%}",
                    ret=f"{np.mean([r for r, _ in recent]):.1f}",
                    eval="-" if last_eval is None else f"{last_eval.get('success_rate', float('nan')):.0%}",
                    refresh=False,
                )

        stop = False
        if pending_evals and step >= pending_evals[0]:
            last_eval, stop = run_evaluation()
            pending_evals = [s for s in pending_evals if s > step]
        # Only between episodes, and after this step's evaluation, so that a resume
        # repeats exactly what an uninterrupted run would have done next.
        if collector.between_episodes and step >= next_checkpoint:
            save_checkpoint()
            next_checkpoint = (step // schedule.checkpoint_every + 1) * schedule.checkpoint_every
        bar.update(collector.num_envs)
        if stop:
            break
    bar.close()
    save_checkpoint()
    writer.close()
    env.close()
    evaluator.close()
    return RunResult(step, episode, eval_csv.rows, wall(), learning_time, eval_time,
                     dict(thread_tuner.updates_on) if thread_tuner is not None else {}, agent.bf16, here)
