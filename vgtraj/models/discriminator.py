"""Spatiotemporal residual discriminator that sees the whole training clip.

The clip is zero-padded to a square (as in LongVideoGAN; ``square=False`` keeps H×W, which saves
the padding's compute, 44 % of a 96×54 frame), lifted to features by a 1×1×1 conv, then four 3-D residual
blocks: the first halves space only, the next three (temporal kernel 5) halve space and time with the
separable [1,3,3,1] FIR. The epilogue flattens space per time step and runs 1-D convolutions over
time, then two dense layers give one logit. Clips of another length than ``num_frames`` are resampled
to the epilogue's time length (so short test clips work; training uses the configured length).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from vgtraj.errors import VgtrajError
from vgtraj.models.layers import EqConv1d, EqConv3d, EqLinear, downsample_fir


class DBlock(nn.Module):
    """conv → conv → ×2 down (space, optionally time), plus a downsampled 1×1×1 skip."""

    def __init__(self, cin: int, cout: int, kt: int, down_time: bool):
        super().__init__()
        self.conv1 = EqConv3d(cin, cin, (kt, 3, 3), activation="lrelu")
        self.conv2 = EqConv3d(cin, cout, (kt, 3, 3), activation="lrelu")
        self.skip = EqConv3d(cin, cout, (1, 1, 1), bias=False)
        self.down_time = down_time

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = downsample_fir(self.conv2(self.conv1(x)), self.down_time, self.training)
        skip = self.skip(downsample_fir(x, self.down_time, self.training))
        return (y + skip) * (1 / math.sqrt(2))


def _halve(n: int) -> int:
    return n // 2  # what downsample_fir (pad 1, kernel 4, stride 2) gives


class Discriminator(nn.Module):
    """``D(video [B,3,T,H,W] in [-1,1])`` → logits [B]."""

    def __init__(self, height: int = 96, width: int = 54, num_frames: int = 128, width_mult: float = 1.0,
                 channels=(128, 256, 512, 512), rgb_channels: int = 64, epilogue_channels: int = 512,
                 dense_channels: int = 512, square: bool = True):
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

        def scale(c: int) -> int:
            return max(1, round(c * width_mult))

        ch = [scale(c) for c in channels]
        self.from_rgb = EqConv3d(3, scale(rgb_channels), (1, 1, 1), activation="lrelu")
        cins = [scale(rgb_channels)] + ch[:-1]
        self.blocks = nn.ModuleList(
            DBlock(a, b, kt=3 if i == 0 else 5, down_time=i > 0) for i, (a, b) in enumerate(zip(cins, ch)))
        e = scale(epilogue_channels)
        self.epilogue = nn.Sequential(
            EqConv1d(ch[-1] * rows * cols, e, 1),  # mixes each time step's flattened space
            EqConv1d(e, e, 3),
        )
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
        b, c, t, h, w = x.shape
        x = x.permute(0, 1, 3, 4, 2).reshape(b, c * h * w, t)  # space flattened per time step
        x = self.epilogue(x)
        if t != self.out_frames:
            x = F.interpolate(x, size=self.out_frames, mode="linear", align_corners=False)
        return self.out(self.dense(x.flatten(1))).squeeze(1)
