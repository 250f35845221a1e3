"""The learner's hyperparameters: one dataclass, every field documented right under it. The
defaults are what the plain command trains every arm and mode with."""
from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import textwrap
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Tuple


@dataclass
class DDPGConfig:
    gamma: float = 0.9
    """discount factor; at 0.9, gamma^51, what a 51-step hold gives up by ending the episode, is negligible"""
    tau: float = 0.01
    """target smoothing coefficient: target = tau * online + (1 - tau) * target"""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor"""
    critic_lr: float = 1e-3
    """Adam learning rate of the critic"""
    actor_lr_final: float | None = 1e-4
    """actor learning rate reached after actor_lr_decay_updates (None: no decay); an actor that keeps
    chasing a critic flat on the goal chatters off it"""
    actor_lr_decay_updates: int = 3_750
    """updates over which the actor learning rate moves linearly from actor_lr to actor_lr_final"""
    batch_size: int = 1024
    """minibatch size sampled from the replay buffer per update; with two updates per 16 transitions,
    128 samples per transition: the update, not the env, is what a step costs on a CPU"""
    buffer_size: int = 1_000_000
    """replay buffer capacity in transitions"""
    learning_starts: int = 2000
    """env steps of uniform random actions before learning and policy actions start"""
    actor_hidden: Tuple[int, ...] = (512, 64)
    """actor hidden layer widths (ReLU), followed by a tanh output"""
    critic_hidden: Tuple[int, ...] = (512, 64)
    """critic hidden layer widths; the first layer takes concat(state, action)"""
    noise: str = "gaussian"
    """exploration noise: one of gaussian, ou, none"""
    noise_sigma: float = 0.2
    """initial exploration noise std, in units of half the action range"""
    noise_decay_steps: int = 0
    """noise calls over which sigma decays linearly to noise_sigma_final (0 = no decay)"""
    noise_sigma_final: float = 0.05
    """exploration noise std after the decay"""
    random_eps: float = 0.1
    """chance per exploring step of a uniform random action instead of the noisy policy action, as in HER's
    random_eps: Gaussian noise around an action saturated against a joint's stop never tries the other side"""
    random_repeat: float = 2.0
    """exponent mu of the zeta distribution, P(k) ~ k^-mu, of how many steps each uniform exploring action
    is held (temporally-extended epsilon-greedy, Dabney et al., 2021; above 1; 0 = one step, HER's
    random_eps): a way off a stop takes many steps of one push"""
    random_repeat_max: int = 20
    """the most steps a held uniform action lasts"""
    ou_theta: float = 0.15
    """mean-reversion rate of the Ornstein-Uhlenbeck noise"""
    updates_per_step: float = 0.125
    """gradient updates per environment transition once learning has started (with a batch of
    envs, a fraction: e.g. 0.25 with 16 envs is 4 updates per batched step)"""
    n_step: int = 1
    """steps summed into each critic target before bootstrapping (n-step returns, as D4PG), cut at
    episode ends; 1: the one-step target of DDPG"""
    policy_delay: int = 1
    """update actor and targets once every this many critic updates"""
    twin_critic: bool = False
    """clipped double Q (TD3, Fujimoto et al. 2018): a second critic, the TD target from the smaller
    of the two target critics' values, the actor following the first; an option, not DDPG"""
    norm: str = "none"
    """normalisation after each hidden linear layer: one of none, layer, batch"""
    obs_norm: bool = True
    """standardise observations with running statistics of the sampled batches"""
    bootstrap_terminations: bool = False
    """research switch: bootstrap through terminations as well, as the seeds' code did (a bug, kept to
    reproduce it)"""
    weight_decay: float = 0.0
    """L2 weight decay of the critic optimiser"""
    grad_clip: float = 0.0
    """max gradient norm for actor and critic (0 = off)"""
    saturation_l2: float = 1.0
    """weight of mean(relu(|u| - saturation_knee)^2) on the actor's pre-tanh outputs u, added to its loss (0 = off):
    an action saturated far into tanh's tails gets no gradient from the critic (tanh'(11) is 1e-9), so a policy
    that flips between full actions on and off the goal stays there although its critic prefers another action"""
    saturation_knee: float = 4.0
    """pre-tanh magnitude past which saturation_l2 pulls back: at 4, tanh = 0.9993 of the full action and
    tanh' = 1.3e-3, so full actions stay free"""
    search_candidates: int = 8
    """uniform random actions the critic scores at each of search_states states of an actor update (0 = off,
    DDPG's actor loss alone): where its best beats the actor's own action by over search_margin, the actor is also
    pulled towards it by search_weight * |mu(s) - a|^2, since the actor's gradient only moves it near its own
    action and a joint pressed on its stop needs one far from it"""
    search_states: int = 1024
    """states of each actor update's batch (its first rows, a random sample) that search_candidates scores"""
    search_margin: float = 0.3
    """how much more the critic must value a candidate than the actor's action before the actor is pulled to it"""
    search_weight: float = 1.0
    """weight of the pull towards a preferred candidate, per state of the searched rows"""
    her_fraction: float = 0.5
    """share of each sampled batch whose goal is replaced by where the finger got to later in the same
    episode, hindsight experience replay's "future" goals (Andrychowicz et al., 2017; 0 = off): the critic
    learns, from every state it visited, which of the places the arm went on to reach are worth what. Needs
    the training loop's goal relabeler (the arm_mj task gives one)"""
    her_horizon: int = 50
    """how many transitions ahead, within the episode, a hindsight goal is drawn from"""
    bf16: bool | None = None
    """bf16 autocast of the networks' matrix products; weights, optimiser state and TD target stay fp32 (None: on where the device has bf16 matrix units: a CPU with AMX or AVX512-BF16, a CUDA GPU)"""

    def __post_init__(self):
        # JSON/argparse round trips turn tuples into lists; keep one canonical type.
        self.actor_hidden = tuple(self.actor_hidden)
        self.critic_hidden = tuple(self.critic_hidden)
        if self.noise not in ("gaussian", "ou", "none"):
            raise ValueError(f"noise must be gaussian, ou or none, got {self.noise!r}")
        if self.norm not in ("none", "layer", "batch"):
            raise ValueError(f"norm must be none, layer or batch, got {self.norm!r}")
        _check(self)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "DDPGConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known - set(REMOVED))
        if unknown:
            raise ValueError(f"unknown {cls.__name__} keys: {', '.join(unknown)}")
        return cls(**cls.as_written(d))

    @classmethod
    def as_written(cls, d: dict[str, Any]) -> dict[str, Any]:
        """A stored config `d` with each field it lacks as the learner that wrote it had it: off, for
        the default learner's additions (ADDITIONS), else the default; a penalty stored without its
        knee was written while the knee was fixed at 2."""
        d = dict(d)
        for name, off in REMOVED.items():
            if name in d and d.pop(name) != off:
                raise ValueError(f"this config was written with {name}, a research switch the learner no longer "
                                 f"has; train it again, or load it with the version that wrote it")
        filled = {**cls().to_dict(), **{k: v for k, v in ADDITIONS.items() if k not in d}, **d}
        if "saturation_knee" not in d and filled["saturation_l2"] > 0:
            filled["saturation_knee"] = 2.0
        return filled

    @classmethod
    def field_help(cls) -> dict[str, str]:
        """Field name -> its docstring, e.g. for argparse help=."""
        return dict(field_docstrings(cls))

    def describe(self) -> str:
        helps = self.field_help()
        lines = []
        for f in dataclasses.fields(self):
            left = f"{f.name} = {getattr(self, f.name)!r}"
            lines.append(f"{left:<32}  # {helps.get(f.name, '')}".rstrip(" #"))
        return "\n".join(lines)


REMOVED = {"action_l2": 0.0, "chain_angles": 0}
"""research switches the learner no longer has, each with its off value: a stored config with them off
loads as if they never existed"""

ADDITIONS = {"actor_lr_final": None, "actor_lr_decay_updates": 0, "saturation_l2": 0.0, "random_eps": 0.0,
             "random_repeat": 0.0, "search_candidates": 0, "her_fraction": 0.0}
"""the default learner's additions to DDPG, each field at its off value: DDPGConfig(**ADDITIONS) is DDPG
(Lillicrap et al., 2016) with this project's networks, batch and replay ratio, for ablations and unit tests"""


@lru_cache(maxsize=None)
def field_docstrings(cls) -> tuple[tuple[str, str], ...]:
    # The docstrings are plain string expressions, invisible at runtime, so read
    # them back from the class source: an annotated assignment followed by a string.
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):  # no source (e.g. frozen build): help is optional
        return ()
    body = tree.body[0].body
    out = []
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)):
            out.append((node.target.id, " ".join(nxt.value.value.split())))
    return tuple(out)


_RANGES = {
    "gamma": (0.0, 1.0, "a discount in [0, 1]"),
    "tau": (0.0, 1.0, "a smoothing rate in [0, 1]"),
    "random_eps": (0.0, 1.0, "a probability in [0, 1]"),
    "her_fraction": (0.0, 1.0, "a share in [0, 1]"),
}
_POSITIVE = ("batch_size", "buffer_size", "updates_per_step", "policy_delay", "n_step", "search_states", "her_horizon",
             "random_repeat_max")
_NON_NEGATIVE = ("actor_lr", "critic_lr", "learning_starts", "actor_lr_decay_updates", "noise_sigma", "noise_decay_steps",
                 "noise_sigma_final", "ou_theta", "weight_decay", "grad_clip",
                 "saturation_l2", "saturation_knee", "search_candidates", "search_margin", "search_weight")
_INTEGERS = ("batch_size", "buffer_size", "learning_starts", "actor_lr_decay_updates", "noise_decay_steps",
             "policy_delay", "n_step", "search_candidates", "search_states", "her_horizon",
             "random_repeat_max")


def _check(cfg: DDPGConfig) -> None:
    """Refuse values that would fail deep inside the learner or silently mean something else."""
    for name in _INTEGERS:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name} must be a whole number, got {value!r}")
    for name in dataclasses.fields(cfg):
        value = getattr(cfg, name.name)
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{name.name} must be a finite number, got {value!r}")
    for name, (low, high, what) in _RANGES.items():
        value = getattr(cfg, name)
        if not low <= value <= high:
            raise ValueError(f"{name} must be {what}, got {value!r}")
    for name in _POSITIVE:
        if getattr(cfg, name) <= 0:
            raise ValueError(f"{name} must be positive, got {getattr(cfg, name)!r}")
    for name in _NON_NEGATIVE:
        if getattr(cfg, name) < 0:
            raise ValueError(f"{name} must be zero or more, got {getattr(cfg, name)!r}")
    if cfg.random_repeat != 0 and not cfg.random_repeat > 1:
        raise ValueError(f"random_repeat must be 0 (off) or a zeta exponent above 1, got {cfg.random_repeat!r}")
    if cfg.random_repeat > 0 and cfg.random_eps == 0:
        raise ValueError(f"random_repeat = {cfg.random_repeat} holds the uniform actions random_eps starts, and random_eps "
                         "is 0: give random_eps above 0, or random_repeat 0 (--random-repeat 0) for no uniform actions")
    if cfg.her_fraction > 0 and cfg.n_step > 1:
        raise ValueError("her_fraction needs n_step = 1: a hindsight goal changes every reward an n-step return sums")
    if cfg.actor_lr_final is not None and not (math.isfinite(cfg.actor_lr_final) and cfg.actor_lr_final > 0):
        raise ValueError(f"actor_lr_final must be positive, got {cfg.actor_lr_final!r}")
    if cfg.actor_lr_final is not None and cfg.actor_lr_decay_updates < 1:
        raise ValueError("actor_lr_final needs actor_lr_decay_updates >= 1: the updates to decay over")
    for name in ("actor_hidden", "critic_hidden"):
        widths = getattr(cfg, name)
        if not widths or any(isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in widths):
            raise ValueError(f"{name} must be one or more layer widths of at least 1, got {list(widths)}")
