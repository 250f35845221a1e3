"""The official score of any policy: the held-out goals of an arm_mj env, the hold rule, and the
record `python -m arm_mj.evaluate --out` writes.

    import gymnasium as gym, arm_mj
    from arm_mj.benchmark import score

    record = score(lambda obs: my_actor(obs), "arm_mj/ThreeLinkTorque-v0")              # one obs at a time
    record = score(lambda batch: my_actor(batch), "arm_mj/ThreeLinkTorque-v0", batched=True)  # (n, obs_dim)
    print(record["success_rate"], record["failures_never_reached"])

Scores are reported on the test goals; choose hyperparameters on `goal_set="validation"`.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

RECORD_FORMAT = "arm_mj.score/1"
"""the `format` of a score record: a reader refuses a record of another format, so an old file is
never read as if its fields meant today's"""

BATCH_WIDTH = 100
"""episodes a batched policy plays in lockstep"""


class PolicyError(ValueError):
    """A policy gave the benchmark something it cannot step an env with."""


class _CheckedPolicy:
    """A policy whose actions are checked against the env's action space: shape, dtype, finite."""

    def __init__(self, policy: Callable, action_shape: tuple[int, ...], batched: bool):
        self.policy, self.action_shape, self.batched = policy, tuple(action_shape), batched
        self.called = False

    def _check(self, obs: np.ndarray, action) -> np.ndarray:
        try:
            action = np.asarray(action, dtype=np.float32)
        except (TypeError, ValueError):
            raise PolicyError(f"the policy returned {type(action).__name__}, not an array of numbers; "
                              f"return an action of shape {self.action_shape}") from None
        want = ((len(obs),) if self.batched else ()) + self.action_shape
        if action.shape != want:
            raise PolicyError(f"the policy returned an action of shape {action.shape} for "
                              f"{'a batch of ' + str(len(obs)) + ' observations' if self.batched else 'one observation'}"
                              f"; it must return shape {want}")
        if not np.all(np.isfinite(action)):
            raise PolicyError("the policy returned a NaN or infinite action; return finite actions "
                              "(the env clips them to its action space)")
        return action

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.called:
            return self._check(obs, self.policy(obs))
        try:
            action = self.policy(obs)
        except Exception as err:  # the user's code: say which input it failed on
            raise PolicyError(f"the policy failed on its first {'batch of observations' if self.batched else 'observation'}, "
                              f"shape {np.shape(obs)} ({type(err).__name__}: {err}); is it this env's policy?") from None
        self.called = True
        return self._check(obs, action)


def _make(env_id_or_env, **kwargs):
    import gymnasium as gym

    import arm_mj  # noqa: F401  (registers the ids)

    if isinstance(env_id_or_env, str):
        try:
            spec = gym.spec(env_id_or_env)
        except gym.error.Error as err:
            raise ValueError(f"unknown env id {env_id_or_env!r} ({err}); use one of gymnasium's registered "
                             f"arm_mj ids, e.g. arm_mj/ThreeLinkTorque-v0") from None
        if not spec.id.startswith("arm_mj/"):
            raise ValueError(f"{env_id_or_env!r} is not an arm_mj env; the benchmark scores arm_mj ids only")
        return (lambda: gym.make(spec.id, **kwargs)), spec.id
    env = env_id_or_env
    if not hasattr(env, "unwrapped") or not hasattr(env.unwrapped, "task"):
        raise ValueError(f"env must be an arm_mj env id or a gymnasium env made from one, got {type(env).__name__}")
    spec = getattr(env, "spec", None)
    return None, (spec.id if spec is not None else "arm_mj/Arm-v0")


def make_record(summary: dict, env_id: str, goal_set: str, results=None, **setting) -> dict:
    """The score record of a goal set's `summary` (`arm_mj.run.heldout.summarize`): its format, the env
    id, the package version, the goal set and its reset seeds, then `setting` (model, mode, goal mode,
    how the policy acted) and the summary; with `results`, each episode under `episodes_detail`."""
    import arm_mj
    from arm_mj.run.heldout import goal_set_seed

    first = goal_set_seed(goal_set)
    record = {"format": RECORD_FORMAT, "env_id": env_id, "arm_mj_version": arm_mj.__version__,
              "goal_set": goal_set, "first_seed": first, "seeds": [first, first + summary["episodes"] - 1],
              **setting, **summary}
    if results is not None:
        record["episodes_detail"] = [r.__dict__ for r in results]
    return record


def _setting(env) -> dict:
    """The model, mode and goal mode of an arm_mj env, as a record names them."""
    task, spec = env.unwrapped.task, getattr(env, "spec", None)
    model = spec.kwargs.get("model", task.arm.name) if spec is not None else task.arm.name
    return {"model": str(model), "mode": task.arm.mode, "goal_mode": task.goal_mode}


def score(policy: Callable, env_id_or_env, goal_set: str = "test", episodes: int = 500,
          batched: bool = False, details: bool = False, **env_kwargs) -> dict:
    """The benchmark's record of `policy` on the env: success rate (the hold rule met within the time
    limit), steps to success, final distance, the ways it failed, the goal set, the env id, its arm,
    mode and goal mode, the package version, the episodes and their reset seeds; with `details`, each
    episode too (`episodes_detail`, as `arm_mj.evaluate --out` writes it).

    `policy` maps one observation to one action, or with `batched` an (n, obs_dim) array to (n, act_dim).
    `env_id_or_env` is an arm_mj Gymnasium id (made with `env_kwargs`; observation="goal" scores a policy
    of the goal observation, one at a time, on the same episodes) or an env made from one.
    Episode i is reset(seed=first_seed + i) of the goal set, the same for every policy."""
    from arm_mj.run.heldout import MAX_EPISODES, evaluate, evaluate_batched, goal_set_seed

    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= MAX_EPISODES:
        raise ValueError(f"episodes must be a whole number from 1 to {MAX_EPISODES:,}, got {episodes!r}")
    first = goal_set_seed(goal_set)
    if not callable(policy):
        raise ValueError(f"policy must be a callable from observation to action, got {type(policy).__name__}")
    factory, env_id = _make(env_id_or_env, **env_kwargs)
    if factory is None and env_kwargs:
        raise ValueError("env keyword arguments go with an env id; this env is made already")
    env = factory() if factory is not None else env_id_or_env
    checked = _CheckedPolicy(policy, env.action_space.shape, batched)
    envs = [env]
    try:
        setting = _setting(env)
        if batched:
            if factory is None:
                raise ValueError("a batched policy needs an env id, so that the benchmark can make its envs")
            if getattr(env.unwrapped, "goal_observation", False):
                raise ValueError("a batched policy takes flat observations; score a policy of the goal "
                                 "observation with batched=False")
            envs += [factory() for _ in range(min(BATCH_WIDTH, episodes) - 1)]
            summary, results = evaluate_batched(envs, checked, episodes, first)
        else:
            summary, results = evaluate(env, checked, episodes, first)
    finally:
        for e in envs[1:] if factory is None else envs:
            e.close()
    return make_record(summary, env_id, goal_set, results if details else None, **setting)


def read_record(record: dict, source: str = "the record") -> dict:
    """`record` if it is a score record of this format with its numbers in range, else a ValueError
    naming what is wrong in `source`."""
    if not isinstance(record, dict):
        raise ValueError(f"{source} is not a JSON object; pass a file written by arm_mj.evaluate --out")
    fmt = record.get("format")
    if fmt != RECORD_FORMAT:
        raise ValueError(f"{source} has format {fmt!r}, not {RECORD_FORMAT!r}: it was written by another version "
                         f"of arm_mj; score the policy again with this one")
    for name in ("success_rate", "mean_final_distance"):
        value = record.get(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{source}: {name} must be a finite number, got {value!r}")
    if not 0 <= record["success_rate"] <= 1:
        raise ValueError(f"{source}: success_rate must be between 0 and 1, got {record['success_rate']!r}")
    episodes = record.get("episodes")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"{source}: episodes must be a whole number >= 1, got {episodes!r}")
    return record
