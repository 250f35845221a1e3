"""The one training loop: act, store, learn; evaluate on a schedule; checkpoint
atomically at episode ends; resume exactly.

Every script that trains (the train CLI, the sweeps, the dm_control bridge,
the speed benchmark) calls `train_agent` with a `RunSpec`; only its env factory
and evaluator differ between them. Read from `train_agent` down: the run is set
up (`_start`), restored (`_restore`), stepped (`_train_steps`, around the core
`act_store_learn`) and checkpointed (`_save`).
"""

from __future__ import annotations

import collections
import contextlib
import csv
import dataclasses
import io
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
class RunSpec:
    """Everything `train_agent` needs to train one run."""

    make_env: Callable[[], object]
    """the training env's factory: one Gymnasium env, or a Gymnasium vector env of several"""
    agent: DDPGConfig
    """the learner's config; a resumed run's checkpoint must hold the same"""
    evaluator: Evaluator
    out: str | Path
    """the run directory"""
    schedule: Schedule
    seed: int
    """seeds the networks, the replay sampling and (with seed_env_reset) the training env"""
    seed_env_reset: bool = True
    """the training env's first reset is reset(seed=seed); False keeps the env's own seeding (a
    dm_control task is seeded at construction)"""
    device: str | None = None
    """torch device (None: cuda when available, else cpu)"""
    resume: bool = False
    """continue from out/checkpoint.pt exactly as an uninterrupted run would have gone on"""
    run_config: dict | None = None
    """the caller's config (JSON-able), kept in config.json and the checkpoint for whoever loads it"""
    metadata: dict | None = None
    """what the run was trained on (JSON-able, e.g. a model's fingerprint), kept in the checkpoint"""
    identity: tuple[str, ...] = ()
    """keys of run_config and metadata that name the run: a resume refuses a checkpoint, config.json
    or spec that disagree on any of them"""
    buffer_capacity: int | None = None
    """replay capacity (None: the agent config's buffer_size)"""
    progress: bool = True
    """a tqdm progress bar"""
    on_evaluation: Callable[[int, dict, float], bool | None] | None = None
    """called as on_evaluation(step, summary, train_time_s) after each evaluation (train_time_s: the
    run's time so far, evaluations excluded); a true return ends the run there"""
    thread_tuner: ThreadTuner | None = None
    """times the updates and picks torch's thread count for them (None: leave it as it is); only
    where any count gives the same numbers (agents.threads.counts_agree)"""
    relabel: Callable | None = None
    """relabel(obs, next_obs, achieved) -> (obs, next_obs, rewards): the task's hindsight goals, which
    agent.her_fraction needs (arm_mj.env.task.ArmTask.relabel)"""

    def __post_init__(self):
        self.out = Path(self.out)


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


@dataclasses.dataclass
class Progress:
    """What a run has done, summed over its resumes: the checkpoint keeps it."""

    step: int = 0
    episode: int = 0
    wall_before_s: float = 0.0
    """wall time of the calls before this one"""
    learning_time_s: float = 0.0
    eval_time_s: float = 0.0
    update_credit: float = 0.0
    """updates owed: updates_per_step per transition, paid in whole updates"""
    recent: collections.deque = dataclasses.field(default_factory=lambda: collections.deque(maxlen=20))
    """(return, success) of the last episodes, for the progress bar"""
    started: float = dataclasses.field(default_factory=time.perf_counter)

    def wall(self) -> float:
        return self.wall_before_s + time.perf_counter() - self.started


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
    """Rows appended to a CSV; on resume, only the rows at or before the checkpoint's step are
    kept, rewritten atomically so that a kill leaves the old file or the new one."""

    def __init__(self, path: Path, fields, keep_until: int | None):
        self.path, self.fields = path, fields
        self.rows = read_rows(path, fields, keep_until) if keep_until is not None else []
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fields)
        writer.writeheader()
        writer.writerows(self.rows)
        data = text.getvalue().encode()
        checkpoint.write_atomically(path, lambda f: f.write(data))
        self.last = dict(self.rows[-1]) if self.rows else None
        """the last row as the file holds it (text), which the checkpoint keeps to recognise the file"""

    def append(self, row: dict) -> None:
        self.rows.append(row)
        self.last = {k: _as_written(row.get(k)) for k in self.fields}
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.fields).writerow(row)


def _as_written(value) -> str:
    """A value as csv writes it."""
    return "" if value is None else str(value)


def read_rows(path: Path, fields, until: int) -> list[dict]:
    """The whole rows of a run's CSV at or before step `until` (none where there is no file)."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return [r for r in csv.DictReader(f) if _whole(r, fields) and int(r["step"]) <= until]


def _whole(row: dict, fields) -> bool:
    """A complete row: a kill while appending can leave the last row torn."""
    return None not in row and all(row.get(k) is not None for k in fields) and row["step"].isdigit()


class RunLogs:
    """A run's episodes.csv, eval.csv and TensorBoard scalars (tb/), cut back to `keep_until` on resume."""

    def __init__(self, out: Path, eval_fields, keep_until: int | None):
        from torch.utils.tensorboard import SummaryWriter

        self.eval_fields = eval_fields
        self.episodes = CsvLog(out / "episodes.csv", EPISODE_FIELDS, keep_until)
        self.evals = CsvLog(out / "eval.csv", ("step", *eval_fields, "wall_time_s"), keep_until)
        self.tb = SummaryWriter(str(out / "tb"), purge_step=keep_until)

    def losses(self, losses: dict, step: int) -> None:
        for name, value in losses.items():
            self.tb.add_scalar(f"train/{name}", value, step)

    def episode(self, progress: Progress, length: int, ep_return: float, info: dict) -> None:
        """Count an episode that ended at `progress.step` and log it."""
        progress.episode += 1
        success = info.get("is_success")
        if success is not None:
            progress.recent.append((ep_return, bool(success)))
        self.episodes.append({
            "episode": progress.episode, "step": progress.step, "length": length, "return": round(ep_return, 4),
            "reward_per_step": round(ep_return / length, 5),
            "success": "" if success is None else int(bool(success)),
            "final_distance": round(float(info["distance"]), 5) if "distance" in info else "",
        })
        self.tb.add_scalar("train/episode_return", ep_return, progress.step)
        self.tb.add_scalar("train/episode_length", length, progress.step)

    def evaluation(self, step: int, summary: dict, wall_s: float) -> None:
        self.evals.append({"step": step, **{k: summary.get(k) for k in self.eval_fields},
                           "wall_time_s": round(wall_s, 1)})
        for name in self.eval_fields:
            if isinstance(summary.get(name), (int, float)):
                self.tb.add_scalar(f"eval/{name}", summary[name], step)

    def close(self) -> None:
        self.tb.close()


class ProgressBar:
    """tqdm over the run's steps, with the recent episodes' success and return and the last evaluation's success."""

    def __init__(self, total: int, initial: int, enabled: bool):
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=initial, disable=not enabled, unit="step", dynamic_ncols=True)
        self.last_eval: dict | None = None

    def show(self, recent) -> None:
        if recent:
            last = self.last_eval
            self.bar.set_postfix(
                success=f"{np.mean([s for _, s in recent]):.0%}", ret=f"{np.mean([r for r, _ in recent]):.1f}",
                eval="-" if last is None else f"{last.get('success_rate', float('nan')):.0%}", refresh=False)

    def update(self, steps: int) -> None:
        self.bar.update(steps)

    def close(self) -> None:
        self.bar.close()


@dataclasses.dataclass
class Run:
    """A run's live objects: its env, learner, replay, collector and what it has done."""

    env: object
    agent: DDPG
    buffer: ReplayBuffer
    collector: "Collector | VectorCollector"
    progress: Progress
    machine: dict

    @property
    def vector(self) -> bool:
        return isinstance(self.collector, VectorCollector)


def train_agent(spec: RunSpec) -> RunResult:
    """Train DDPG on `spec.make_env()` under `spec.schedule`, writing into `spec.out`.

    Writes config.json, episodes.csv, eval.csv (step, the evaluator's fields and wall time),
    TensorBoard scalars in tb/ and checkpoint.pt (atomically, at episode ends). A new run refuses
    a directory that holds a run's files; a resume refuses one whose files belong to another run
    than its checkpoint (RunMismatchError); one process at a time holds the directory
    (RunDirectoryError).
    """
    if spec.agent.her_fraction > 0 and spec.relabel is None:
        raise ValueError("her_fraction needs a goal relabeler for this env (the arm_mj task's); this one has none: "
                         "leave her_fraction at 0")
    if not spec.resume:
        check_fresh(spec.out)
    with RunLock(spec.out):
        state = checkpoint.load(spec.out) if spec.resume else None
        if state is not None:
            check_resumable(spec, state)
        run = _start(spec)
        try:
            if state is not None:
                check_budget(spec, state, run.collector.num_envs)
            checkpoint.write_json(spec.out / "config.json", {
                "run": spec.run_config or {}, "agent": spec.agent.to_dict(), "identity": run_identity(spec)})
            if state is not None:
                _restore(spec, run, state)
            logs = RunLogs(spec.out, spec.evaluator.fields, run.progress.step if state is not None else None)
            run.progress.started = time.perf_counter()
            _train_steps(spec, run, logs)
            _save(spec, run, logs)
            logs.close()
        finally:
            run.env.close()
            spec.evaluator.close()
    p = run.progress
    return RunResult(p.step, p.episode, logs.evals.rows, p.wall(), p.learning_time_s, p.eval_time_s,
                     dict(spec.thread_tuner.updates_on) if spec.thread_tuner is not None else {}, run.agent.bf16,
                     run.machine)


def _start(spec: RunSpec) -> Run:
    """A fresh run's env, agent, replay and collector (whose first reset starts the first episodes)."""
    env = spec.make_env()
    vector = isinstance(env, gym.vector.VectorEnv)
    obs_space = env.single_observation_space if vector else env.observation_space
    act_space = env.single_action_space if vector else env.action_space
    obs_dim = obs_space.shape[0]
    agent = DDPG(obs_dim, act_space.low, act_space.high, spec.agent, device=spec.device, seed=spec.seed)
    buffer = ReplayBuffer(spec.buffer_capacity or spec.agent.buffer_size, obs_dim, act_space.shape[0],
                          seed=spec.seed + 1, stride=env.num_envs if vector else 1)
    collector = (VectorCollector if vector else Collector)(env, agent, buffer,
                                                           seed=spec.seed if spec.seed_env_reset else None)
    return Run(env, agent, buffer, collector, Progress(), machine.describe(agent.device))


def act_store_learn(run: Run, cfg: DDPGConfig, timed_update, relabel: Callable | None):
    """One step of every env: act (uniform random actions before learning_starts), store the
    transitions, then run the updates they earn. Returns the episodes that ended, as (length,
    return, last info), and the last update's losses (None where none ran)."""
    progress = run.progress
    learning = progress.step >= cfg.learning_starts
    started = time.perf_counter()
    finished = run.collector.collect(random_actions=not learning)
    progress.step += run.collector.num_envs
    losses = None
    if progress.step >= cfg.learning_starts:
        progress.update_credit += cfg.updates_per_step * run.collector.num_envs
        while progress.update_credit >= 1.0:
            batch = sample_batch(run.buffer, cfg, relabel)
            with timed_update:
                losses = run.agent.update(batch)
            progress.update_credit -= 1.0
    if learning:
        progress.learning_time_s += time.perf_counter() - started
    return finished, losses


def _train_steps(spec: RunSpec, run: Run, logs: RunLogs) -> None:
    """Step the run to the schedule's end (or until on_evaluation stops it): log, evaluate when due,
    checkpoint between episodes when due."""
    progress, n, every = run.progress, run.collector.num_envs, spec.schedule.checkpoint_every
    pending = [s for s in spec.schedule.eval_steps if s > progress.step]
    next_checkpoint = (progress.step // every + 1) * every
    timed_update = spec.thread_tuner if spec.thread_tuner is not None else contextlib.nullcontext()
    bar = ProgressBar(spec.schedule.total_steps, progress.step, spec.progress)
    while progress.step < spec.schedule.total_steps:
        finished, losses = act_store_learn(run, spec.agent, timed_update, spec.relabel)
        if losses is not None and progress.step % 1000 < n:
            logs.losses(losses, progress.step)
        for length, ep_return, info in finished:
            logs.episode(progress, length, ep_return, info)
            bar.show(progress.recent)
        stop = False
        if pending and progress.step >= pending[0]:
            bar.last_eval, stop = _evaluate(spec, run, logs)
            pending = [s for s in pending if s > progress.step]
        # Only between episodes, and after this step's evaluation, so that a resume
        # repeats exactly what an uninterrupted run would have done next.
        if run.collector.between_episodes and progress.step >= next_checkpoint:
            _save(spec, run, logs)
            next_checkpoint = (progress.step // every + 1) * every
        bar.update(n)
        if stop:
            break
    bar.close()


def _evaluate(spec: RunSpec, run: Run, logs: RunLogs) -> tuple[dict, bool]:
    """Score the greedy policy now; (summary, whether on_evaluation ends the run)."""
    progress = run.progress
    started = time.perf_counter()
    summary = spec.evaluator(GreedyPolicy(run.agent), progress.step)
    progress.eval_time_s += time.perf_counter() - started
    logs.evaluation(progress.step, summary, progress.wall())
    if spec.on_evaluation is None:
        return summary, False
    return summary, bool(spec.on_evaluation(progress.step, summary, progress.wall() - progress.eval_time_s))


def _save(spec: RunSpec, run: Run, logs: RunLogs) -> None:
    """Write checkpoint.pt atomically: everything a resume needs to go on as the run would have."""
    p, vector = run.progress, run.vector
    checkpoint.save({
        "run_config": spec.run_config or {}, "metadata": spec.metadata or {}, "identity": run_identity(spec),
        "agent": run.agent.state_dict(), "buffer": run.buffer.state_dict(), "evaluator": spec.evaluator.state_dict(),
        "env_rng": None if vector else run.collector.rng_state_at_episode_start,
        "collector": run.collector.state_dict() if vector else None,
        "step": p.step, "episode": p.episode, "wall_time_s": p.wall(),
        "learning_time_s": p.learning_time_s, "eval_time_s": p.eval_time_s, "update_credit": p.update_credit,
        "recent": [list(r) for r in p.recent], "obs_dim": run.agent.obs_dim, "act_dim": run.agent.act_dim,
        "bf16": run.agent.bf16, "machine": run.machine,
        "last_rows": {"episodes.csv": logs.episodes.last, "eval.csv": logs.evals.last},
    }, spec.out / "checkpoint.pt")


def _restore(spec: RunSpec, run: Run, state: dict) -> None:
    """Put a fresh run back where the checkpoint left it."""
    run.buffer.load_state_dict(state["buffer"])
    spec.evaluator.load_state_dict(state.get("evaluator", {}))
    run.progress = Progress(
        step=state["step"], episode=state["episode"], wall_before_s=state["wall_time_s"],
        learning_time_s=state.get("learning_time_s", 0.0), eval_time_s=state.get("eval_time_s", 0.0),
        update_credit=state.get("update_credit", 0.0),
        recent=collections.deque((tuple(r) for r in state["recent"]), maxlen=20))
    _resume_notes(spec.out, state, run)
    # After the collector's first reset, which starts every env's exploration afresh: a vector
    # run's checkpoint is taken mid-episode, and its noise and held actions resume as they were.
    run.agent.load_state_dict(state["agent"])
    if run.vector:
        run.collector.load_state_dict(state["collector"])
        return
    # Checkpoints of one env are taken at episode ends, so the run continues with a fresh
    # episode drawn from the environment's generator as it was then.
    if state["env_rng"] is not None:
        set_rng_state(run.env.unwrapped.np_random, state["env_rng"])
    run.collector.restart_episode()


def _resume_notes(out: Path, state: dict, run: Run) -> None:
    """Say on stderr where a resume cannot follow the uninterrupted curve: another precision or machine."""
    agent, here, step = run.agent, run.machine, state["step"]
    trained_bf16 = state.get("bf16")
    if trained_bf16 is not None and trained_bf16 != agent.bf16:
        # bf16 follows the device when the config leaves it open, and a resume may change the device.
        print(f"note: {out} trained its updates in {precision_name(trained_bf16)} and resumes them in "
              f"{precision_name(agent.bf16)} on this {agent.device.type} (bf16 runs where it has bf16 matrix "
              f"units), so from step {step:,} its curve differs from an uninterrupted run's; a fresh run "
              f"with the agent's bf16 set (the train CLI's --bf16 / --no-bf16) keeps one precision",
              file=sys.stderr)
    moved = machine.differences(state.get("machine"), here)
    if moved:
        # Only a note: success rates carry over between machines, the exact curve does not.
        trained_on = state["machine"]
        print(f"note: {out} trained on another machine ("
              f"{', '.join(f'{k} {trained_on.get(k)} -> {here.get(k)}' for k in moved)}), whose kernels may round "
              f"differently, so from step {step:,} its curve can differ from an uninterrupted run's there "
              f"(arm_mj/run/machine.py)", file=sys.stderr)


def run_identity(spec: RunSpec) -> dict:
    """The values of spec.identity's keys, from the run config and the metadata."""
    return _identity({**(spec.run_config or {}), **(spec.metadata or {})}, spec.identity)


def _identity(values: dict, keys) -> dict:
    return {k: values[k] for k in keys if k in values}


def _stored_identity(record: dict, keys) -> dict:
    """The identity a checkpoint or config.json stored, or one read off its run config (and metadata)."""
    if isinstance(record.get("identity"), dict):
        return record["identity"]
    return _identity({**record.get("run_config", record.get("run", {})), **record.get("metadata", {})}, keys)


def _disagreements(a: dict, b: dict) -> list[str]:
    return [f"{k} {a[k]!r} against {b[k]!r}" for k in sorted(a.keys() & b.keys()) if a[k] != b[k]]


def check_resumable(spec: RunSpec, state: dict) -> None:
    """Refuse a resume whose checkpoint, config.json or CSVs belong to another run, naming what differs."""
    out = spec.out
    changed = config_changes(state["agent"]["config"], spec.agent.to_dict())
    if changed:
        raise RunMismatchError(
            f"{out} holds a run trained with another agent config (differs in {', '.join(changed)}); "
            f"resuming it would mix two learners: give this run its own directory")
    ours = _stored_identity(state, spec.identity)
    differ = _disagreements(ours, run_identity(spec))
    if differ:
        raise RunMismatchError(f"{out}/checkpoint.pt belongs to another run than this one ({'; '.join(differ)}): "
                               f"resume it with its own settings, or train into a fresh --out")
    _check_config_json(out, state, spec.identity)
    _check_csvs(spec, state)


def _check_config_json(out: Path, state: dict, keys) -> None:
    path = out / "config.json"
    if not path.exists():
        return
    try:
        stored = json.loads(path.read_text())
        agent = stored["agent"]
    except (ValueError, KeyError, TypeError):
        raise RunMismatchError(f"{path} is not a run's config (unreadable, or no agent settings): restore it, "
                               f"or remove it to let the resume write it again") from None
    where = f"{path} belongs to another run than {out}/checkpoint.pt"
    changed = config_changes(agent, state["agent"]["config"])
    if changed:
        raise RunMismatchError(f"{where} (their agent configs differ in {', '.join(changed)}): put the "
                               f"checkpoint back in its own run directory, or train into a fresh --out")
    differ = _disagreements(_stored_identity(stored, keys), _stored_identity(state, keys))
    if differ:
        raise RunMismatchError(f"{where} ({'; '.join(differ)}): put the checkpoint back in its own run "
                               f"directory, or train into a fresh --out")


def _check_csvs(spec: RunSpec, state: dict) -> None:
    """The last row at or before the checkpoint's step of episodes.csv and eval.csv must be the one
    the checkpoint saw (a file with no row up to it was recreated, and is cut back to the header)."""
    fields = {"episodes.csv": EPISODE_FIELDS, "eval.csv": ("step", *spec.evaluator.fields, "wall_time_s")}
    for name, last in (state.get("last_rows") or {}).items():
        rows = read_rows(spec.out / name, fields[name], state["step"]) if name in fields else []
        if rows and last is not None and dict(rows[-1]) != last:
            found, saw = rows[-1], last
            differ = [k for k in fields[name] if found.get(k) != saw.get(k)]
            raise RunMismatchError(
                f"{spec.out / name} belongs to another run than {spec.out}/checkpoint.pt: its last row up to step "
                f"{state['step']:,} differs from the checkpoint's in {', '.join(differ)}; put the checkpoint back "
                f"in its own run directory, or train into a fresh --out")


def check_budget(spec: RunSpec, state: dict, num_envs: int) -> None:
    """Refuse a resume to fewer steps than the checkpoint has; a finished run's last batched step may
    pass its budget by up to num_envs - 1."""
    total = spec.schedule.total_steps
    if state["step"] > -(-total // num_envs) * num_envs:
        raise RunMismatchError(
            f"{spec.out} has already trained {state['step']:,} steps, more than the {total:,} asked "
            f"for: ask for at least {state['step']:,} steps to extend it")


def config_changes(a: dict | None, b: dict) -> list[str]:
    """Keys of two agent configs whose values differ once both are as JSON stores them (tuples
    read back as lists); none when `a` is None (a record that stores no config).

    A DDPGConfig field missing from the stored `a` counts as what the learner that wrote it did
    (DDPGConfig.as_written)."""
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
