"""Actor and critic MLPs (DDPG paper layout, cleanrl-style action scaling)."""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch import nn

from . import fused

FINAL_INIT = 3e-3
"""final layers start near zero so initial actions and Q values are small (DDPG paper)"""


def _norm_layer(kind: str, width: int) -> nn.Module:
    if kind == "layer":
        return nn.LayerNorm(width)
    if kind == "batch":
        return nn.BatchNorm1d(width)
    if kind == "none":
        return nn.Identity()
    raise ValueError(f"norm must be none, layer or batch, got {kind!r}")


class MLP(nn.Sequential):
    """(Linear, norm, ReLU) per hidden layer, then a Linear: a plain Sequential (its state-dict
    keys too), whose forward under CPU bf16 autocast runs each Linear, with the ReLU right after
    it if there is one, as one fused kernel (agents/fused.py) with the same numbers; a norm layer
    between them runs as it is."""

    fuse_cpu_bf16 = True
    """use the fused kernel where it applies (False: the plain Sequential forward)"""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not (self.fuse_cpu_bf16 and fused.applies(x)):
            return super().forward(x)
        layers = [m for m in self if not isinstance(m, nn.Identity)]
        i = 0
        while i < len(layers):
            layer = layers[i]
            if type(layer) is nn.Linear:
                relu = i + 1 < len(layers) and type(layers[i + 1]) is nn.ReLU
                x = fused.linear_bf16(x, layer, relu=relu)
                i += 2 if relu else 1
            else:
                x = layer(x)
                i += 1
        return x


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int, norm: str = "none") -> MLP:
    layers: list[nn.Module] = []
    for width in hidden:
        # In place: the same gradients (ReLU backward reads its output), and one less
        # activation-sized write per layer, which speeds the update up.
        layers += [nn.Linear(in_dim, width), _norm_layer(norm, width), nn.ReLU(inplace=True)]
        in_dim = width
    final = nn.Linear(in_dim, out_dim)
    nn.init.uniform_(final.weight, -FINAL_INIT, FINAL_INIT)
    nn.init.uniform_(final.bias, -FINAL_INIT, FINAL_INIT)
    layers.append(final)
    return MLP(*layers)


class Actor(nn.Module):
    def __init__(self, obs_dim: int, action_low, action_high,
                 hidden: Sequence[int] = (512, 64), norm: str = "none"):
        super().__init__()
        low = torch.as_tensor(np.asarray(action_low, dtype=np.float32))
        high = torch.as_tensor(np.asarray(action_high, dtype=np.float32))
        self.net = mlp(obs_dim, hidden, low.numel(), norm)
        # Buffers, not parameters: they move with .to(device) and are saved in the
        # state dict, but the optimiser never touches them.
        self.register_buffer("action_scale", (high - low) / 2.0)
        self.register_buffer("action_bias", (high + low) / 2.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.squash(self.net(obs))

    def squash(self, pre_tanh: torch.Tensor) -> torch.Tensor:
        """Actions from the network's pre-tanh outputs."""
        return torch.tanh(pre_tanh) * self.action_scale + self.action_bias


class Critic(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int,
                 hidden: Sequence[int] = (512, 64), norm: str = "none"):
        super().__init__()
        self.net = mlp(obs_dim + act_dim, hidden, 1, norm)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, action], dim=-1))


class ObsNormalizer(nn.Module):
    """Running mean and variance of observations; inputs are standardised and clipped.

    Features of very different scales (the arm's 0.05-sized goal offsets next to
    unit-sized joint points) otherwise reach the first layer unevenly.
    """

    def __init__(self, obs_dim: int, clip: float = 5.0, eps: float = 1e-8):
        super().__init__()
        self.clip, self.eps = clip, eps
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(obs_dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(obs_dim, dtype=torch.float64))

    @torch.no_grad()
    def update(self, batch: torch.Tensor) -> None:
        # Chan et al.'s parallel update of mean and variance.
        batch = batch.to(torch.float64)
        n = batch.shape[0]
        b_mean, b_var = batch.mean(0), batch.var(0, unbiased=False)
        total = self.count + n
        delta = b_mean - self.mean
        self.mean += delta * n / total
        self.var.copy_((self.var * self.count + b_var * n + delta**2 * self.count * n / total) / total)
        self.count.copy_(total)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        scaled = (obs - self.mean.to(obs.dtype)) / torch.sqrt(self.var.to(obs.dtype) + self.eps)
        return scaled.clamp(-self.clip, self.clip)
