"""Exponential moving average of the generator (StyleGAN-style half-life with ramp-up).

The half-life is measured in training clips (kimg) rather than optimiser steps, so the averaging
horizon does not change when the batch size or the number of GPUs does.
"""

from __future__ import annotations

import torch
from torch import nn


def ema_beta(batch_clips: int, nimg: int, half_life_kimg: float, rampup_kimg: float | None) -> float:
    """Per-step decay for a step of ``batch_clips`` clips after ``nimg`` clips have been seen.

    With ramp-up the effective half-life grows linearly from 0 to ``half_life_kimg`` over the first
    ``rampup_kimg`` (so G_ema starts as a near-copy of G and does not average in random early weights).
    """
    half_life = half_life_kimg * 1000.0
    if rampup_kimg:
        half_life = min(half_life, half_life * nimg / (rampup_kimg * 1000.0))
    if half_life <= 0:
        return 0.0
    return 0.5 ** (batch_clips / half_life)


@torch.no_grad()
def update_ema(ema: nn.Module, model: nn.Module, beta: float) -> None:
    """``ema <- beta * ema + (1 - beta) * model`` for parameters and float buffers; others are copied."""
    for p_ema, p in zip(ema.parameters(), model.parameters(), strict=True):
        p_ema.lerp_(p.detach().to(p_ema.dtype), 1.0 - beta)
    for b_ema, b in zip(ema.buffers(), model.buffers(), strict=True):
        if b_ema.is_floating_point():
            b_ema.lerp_(b.to(b_ema.dtype), 1.0 - beta)
        else:
            b_ema.copy_(b)
