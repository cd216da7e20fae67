"""Spatiotemporal residual discriminator that sees the whole training clip.

The clip is zero-padded to a square (as in LongVideoGAN; ``square=False`` keeps H×W, which saves
the padding's compute, 44 % of a 96×54 frame), lifted to features by a 1×1×1 conv, then four 3-D residual
blocks: the first (temporal kernel 1) halves space only, the next three (temporal kernel 5) halve space
and time with the separable [1,3,3,1] FIR. The epilogue flattens space per time step and runs four 1-D
convolutions over time, then two dense layers give one logit. Clips of another length than
``num_frames`` are resampled to the epilogue's time length (so short test clips work; training uses
the configured length). Widths at ``width_mult`` 1 are the reference's (46.4M parameters).

``mbstd_group`` > 1 adds StyleGAN's minibatch standard deviation before the epilogue (not in the
reference): one channel holding how much the clips of a group differ, so a generator that draws the
same clip for every noise is easy to tell apart from real data. It mixes clips of a group, so a
logit then depends on the other clips of its group.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from vgtraj.errors import VgtrajError
from vgtraj.models.layers import EqConv1d, EqConv3d, EqLinear, activate, downsample_fir


class DBlock(nn.Module):
    """conv0 + bias + leaky ReLU → conv1 → ×2 down (space, optionally time) → bias + leaky ReLU,
    plus a downsampled 1×1×1 skip; sum × √0.5 (the reference order)."""

    def __init__(self, cin: int, cout: int, kt: int, down_time: bool):
        super().__init__()
        self.conv0 = EqConv3d(cin, cin, (kt, 3, 3), activation="lrelu")
        self.conv1 = EqConv3d(cin, cout, (kt, 3, 3), bias=False)
        self.bias = nn.Parameter(torch.zeros(cout))
        self.skip = EqConv3d(cin, cout, (1, 1, 1), bias=False)
        self.down_time = down_time

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = downsample_fir(self.conv1(self.conv0(x)), self.down_time)
        y = activate(y + self.bias.to(y.dtype)[None, :, None, None, None], "lrelu")
        skip = self.skip(downsample_fir(x, self.down_time))
        return (y + skip) * (1 / math.sqrt(2))


def minibatch_std(x: torch.Tensor, group: int) -> torch.Tensor:
    """Append one channel: the std over each group of clips, averaged over features, time and space."""
    b = x.shape[0]
    g = min(group, b)
    if b % g:
        g = math.gcd(b, g)
    y = x.float().reshape(g, -1, *x.shape[1:])  # [G, B/G, C, T, H, W]: clip i is in group i % (B/G)
    std = (y.var(dim=0, unbiased=False) + 1e-8).sqrt().mean(dim=(1, 2, 3, 4))  # [B/G]
    std = std.repeat(g).to(x.dtype)[:, None, None, None, None].expand(b, 1, *x.shape[2:])
    return torch.cat([x, std], dim=1)


def _halve(n: int) -> int:
    return n // 2  # what downsample_fir (pad 1, kernel 4, stride 2) gives


class Discriminator(nn.Module):
    """``D(video [B,3,T,H,W] in [-1,1])`` → logits [B]."""

    def __init__(self, height: int = 96, width: int = 54, num_frames: int = 128, width_mult: float = 1.0,
                 channels=(64, 128, 256, 512), rgb_channels: int = 32, epilogue_channels: int = 1024,
                 epilogue_layers: int = 4, dense_channels: int = 1024, square: bool = True,
                 mbstd_group: int = 0):
        super().__init__()
        self.height, self.width, self.num_frames = height, width, num_frames
        self.padded = (max(height, width),) * 2 if square else (height, width)
        rows, cols, frames = *self.padded, num_frames
        for down_time in (False, True, True, True):
            rows, cols, frames = _halve(rows), _halve(cols), _halve(frames) if down_time else frames
        if min(rows, cols, frames) < 1:
            raise VgtrajError(f"discriminator needs clips of at least 8 frames and 16 px, got {num_frames} "
                              f"frames of {height}x{width}")
        self.out_frames = frames
        self.mbstd_group = mbstd_group

        def scale(c: int) -> int:
            return max(1, round(c * width_mult))

        ch = [scale(c) for c in channels]
        self.from_rgb = EqConv3d(3, scale(rgb_channels), (1, 1, 1), activation="lrelu")
        cins = [scale(rgb_channels)] + ch[:-1]
        self.blocks = nn.ModuleList(
            DBlock(a, b, kt=1 if i == 0 else 5, down_time=i > 0) for i, (a, b) in enumerate(zip(cins, ch)))
        e = scale(epilogue_channels)
        flat = (ch[-1] + (1 if mbstd_group > 1 else 0)) * rows * cols
        self.epilogue = nn.Sequential(  # the first mixes each time step's flattened space, the rest time
            EqConv1d(flat, e, 1), *[EqConv1d(e, e, 3) for _ in range(epilogue_layers - 1)])
        self.dense = EqLinear(e * frames, scale(dense_channels), activation="lrelu")
        self.out = EqLinear(scale(dense_channels), 1)

    def forward(self, video: torch.Tensor) -> torch.Tensor:
        if video.ndim != 5 or video.shape[1] != 3 or tuple(video.shape[3:]) != (self.height, self.width):
            raise VgtrajError(f"discriminator expects [B,3,T,{self.height},{self.width}], got {tuple(video.shape)}")
        if video.shape[2] < 8:
            raise VgtrajError(f"discriminator needs at least 8 frames, got {video.shape[2]}")
        pad_h, pad_w = self.padded[0] - self.height, self.padded[1] - self.width
        x = F.pad(video, (pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2))
        x = self.from_rgb(x)
        for block in self.blocks:
            x = block(x)
        if self.mbstd_group > 1:
            x = minibatch_std(x, self.mbstd_group)
        b, c, t, h, w = x.shape
        x = x.permute(0, 1, 3, 4, 2).reshape(b, c * h * w, t)  # space flattened per time step
        x = self.epilogue(x)
        if t != self.out_frames:
            x = F.interpolate(x, size=self.out_frames, mode="linear", align_corners=False)
        return self.out(self.dense(x.flatten(1))).squeeze(1)
