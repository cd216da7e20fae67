"""Lookahead-minmax (Chavdarova et al., ICLR 2021): slow copies of both players' weights.

Every ``k`` iterations the slow weights move a fraction ``alpha`` of the way to where G and D went, and
G and D restart from there. Plain alternating Adam lets G and D circle each other; the demo's G jumps
about a third of the distance between two real clips each step and comes back (``dynamics/g_drift_l1``,
docs/learning.md). Pulling both back to a point between the ends of each k-step excursion damps that
rotation, where an EMA of G alone only averages it out of the samples.
"""

from __future__ import annotations

import torch
from torch import nn


class SlowWeights(nn.Module):
    """The slow weights of the parameters of ``modules``, as buffers (so checkpoints hold them and a
    resumed run repeats the uninterrupted one)."""

    def __init__(self, *modules: nn.Module):
        super().__init__()
        for i, p in enumerate(_parameters(modules)):
            self.register_buffer(f"slow{i}", p.detach().clone())

    @torch.no_grad()
    def sync(self, alpha: float, *modules: nn.Module) -> None:
        """``slow <- slow + alpha * (fast - slow)``, then ``fast <- slow``, for every parameter."""
        for p, slow in zip(_parameters(modules), self.buffers(), strict=True):
            slow.lerp_(p.detach(), alpha)
            p.copy_(slow)


def _parameters(modules) -> list[torch.Tensor]:
    return [p for m in modules for p in m.parameters()]
