"""Input features an agent may derive from its observation before its networks see it."""
from __future__ import annotations

import torch


def chain_angles(obs: torch.Tensor, links: int) -> torch.Tensor:
    """(..., 2 * links): cos and sin of each joint angle of a planar chain, read off its points.

    The observation must open with the chain's `links` end points, (x, y) each, the base at the
    origin, as the arm's does (elbows then finger, / R). The first joint's angle is its link's
    direction; each other joint's is relative to the link before it, where the joint stops sit.
    Points alone give these angles only through products of coordinates, so a ReLU network
    learns a stop as a curved surface in its input; as features, a stop is a plane.
    """
    points = obs[..., : 2 * links].unflatten(-1, (links, 2))
    starts = torch.cat([torch.zeros_like(points[..., :1, :]), points[..., :-1, :]], dim=-2)
    links_dir = points - starts
    links_dir = links_dir / links_dir.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    x_axis = torch.zeros_like(links_dir[..., :1, :])
    x_axis[..., 0] = 1.0
    before = torch.cat([x_axis, links_dir[..., :-1, :]], dim=-2)
    cos = (before * links_dir).sum(-1)
    sin = before[..., 0] * links_dir[..., 1] - before[..., 1] * links_dir[..., 0]
    return torch.cat([cos, sin], dim=-1)
