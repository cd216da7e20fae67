"""Building blocks shared by the generator and the discriminator.

Equalised learning rate (weights stored at unit variance, scaled at run time) keeps Adam's effective
step the same for every layer; the modulated convolution applies a per-sample, per-time-step style,
which is what lets one generator pass cover a video of any length.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from scipy import signal
from torch import nn

LRELU_SLOPE = 0.2
LRELU_GAIN = math.sqrt(2.0)


def conv_layout(x: torch.Tensor, training: bool) -> torch.Tensor:
    """Channels-last for CPU training: oneDNN's 3-D convolutions (backward above all) run 3-7x faster in
    that layout at the narrow widths the CPU presets use. Modules in eval mode (G_ema, generation) keep
    the default layout, whose results do not depend on the batch size, so a generated clip is the same
    whatever ``--batch`` produced it. Other devices keep the layout they were given."""
    if training and x.device.type == "cpu":
        return x.contiguous(memory_format=torch.channels_last_3d)
    return x


def count_params(module: nn.Module) -> int:
    """Number of trainable parameters (the figure the benchmarks report)."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def activate(x: torch.Tensor, activation: str) -> torch.Tensor:
    if activation == "lrelu":
        return F.leaky_relu(x, LRELU_SLOPE) * LRELU_GAIN
    if activation == "linear":
        return x
    raise ValueError(f"unknown activation {activation!r}")


class EqLinear(nn.Module):
    """Fully connected layer with equalised learning rate and an optional lr multiplier (mapping net)."""

    def __init__(self, in_features: int, out_features: int, bias: bool = True, bias_init: float = 0.0,
                 lr_mul: float = 1.0, activation: str = "linear"):
        super().__init__()
        self.weight = nn.Parameter(torch.randn(out_features, in_features) / lr_mul)
        self.bias = nn.Parameter(torch.full((out_features,), float(bias_init) / lr_mul)) if bias else None
        self.weight_gain = lr_mul / math.sqrt(in_features)
        self.bias_gain = lr_mul
        self.activation = activation

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        bias = None if self.bias is None else self.bias * self.bias_gain
        return activate(F.linear(x, self.weight * self.weight_gain, bias), self.activation)


class EqConv3d(nn.Module):
    """Plain 3-D convolution with equalised lr; spatial 'same' padding, temporal padding optional."""

    def __init__(self, in_channels: int, out_channels: int, kernel: tuple[int, int, int], bias: bool = True,
                 activation: str = "linear", pad_time: bool = True):
        super().__init__()
        self.weight = nn.Parameter(torch.randn(out_channels, in_channels, *kernel))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        self.weight_gain = 1.0 / math.sqrt(in_channels * math.prod(kernel))
        kt, kh, kw = kernel
        self.padding = (kt // 2 if pad_time else 0, kh // 2, kw // 2)
        self.activation = activation

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.conv3d(conv_layout(x, self.training), self.weight * self.weight_gain, self.bias, padding=self.padding)
        return activate(x, self.activation)


class EqConv1d(nn.Module):
    """1-D convolution over time with equalised lr ('same' padding), for the discriminator epilogue."""

    def __init__(self, in_channels: int, out_channels: int, kernel: int, activation: str = "lrelu"):
        super().__init__()
        self.weight = nn.Parameter(torch.randn(out_channels, in_channels, kernel))
        self.bias = nn.Parameter(torch.zeros(out_channels))
        self.weight_gain = 1.0 / math.sqrt(in_channels * kernel)
        self.activation = activation

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pad = self.weight.shape[-1] // 2
        return activate(F.conv1d(x, self.weight * self.weight_gain, self.bias, padding=pad), self.activation)


class ModConv3d(nn.Module):
    """StyleGAN2 modulated convolution with one style per sample *and time step*.

    Input activations are scaled by the style of their own time step, then one ordinary conv3d runs
    (shared weights, no grouped conv); demodulation uses the style at each output step. The temporal
    axis is convolved 'valid' (no padding): the caller supplies extra context frames and the output
    is ``kt - 1`` steps shorter, so no zero-padding edge ever reaches the video.
    """

    def __init__(self, in_channels: int, out_channels: int, w_dim: int, kernel: tuple[int, int, int],
                 demodulate: bool = True, activation: str = "lrelu", bias: bool = True,
                 magnitude_beta: float | None = 0.999):
        super().__init__()
        self.affine = EqLinear(w_dim, in_channels, bias_init=1.0)
        self.weight = nn.Parameter(torch.randn(out_channels, in_channels, *kernel))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        self.weight_gain = 1.0 / math.sqrt(in_channels * math.prod(kernel))
        self.kernel = kernel
        self.demodulate = demodulate
        self.activation = activation
        # Input normalised by a running mean of its square (as the reference): keeps every layer's input
        # at unit magnitude whatever the previous layers drift to. Updated in training mode only, so
        # G_ema and generation see a fixed scale (and chunked synthesis stays exact).
        self.magnitude_beta = magnitude_beta
        if magnitude_beta is not None:
            self.register_buffer("magnitude_ema", torch.ones(()))

    def forward(self, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """x [B,Cin,T,H,W], w [B,w_dim,T] (aligned with x) → [B,Cout,T-kt+1,H,W]."""
        kt, kh, kw = self.kernel
        if self.magnitude_beta is not None:
            if self.training:
                with torch.no_grad():
                    self.magnitude_ema.lerp_(x.detach().float().square().mean(), 1.0 - self.magnitude_beta)
            x = x * self.magnitude_ema.rsqrt().to(x.dtype)
        styles = self.affine(w.transpose(1, 2)).transpose(1, 2)  # [B,Cin,T]
        weight = self.weight * self.weight_gain
        y = F.conv3d(conv_layout(x * styles[..., None, None], self.training), weight, padding=(0, kh // 2, kw // 2))
        if self.demodulate:
            t_out = y.shape[2]
            s_out = styles[:, :, kt // 2: kt // 2 + t_out]  # style at each output step's centre
            wsq = weight.float().square().sum(dim=(2, 3, 4))  # [Cout,Cin]
            demod = torch.rsqrt(torch.einsum("oi,bit->bot", wsq, s_out.float().square()) + 1e-8)
            y = y * demod.to(y.dtype)[..., None, None]
        if self.bias is not None:
            y = y + self.bias.to(y.dtype)[None, :, None, None, None]
        return activate(y, self.activation)


class GroupWhitening(nn.Module):
    """BatchNorm that also decorrelates channels: each group of ``group`` channels is whitened over batch,
    time and space by ``iterations`` Newton-Schulz steps towards the inverse square root of its covariance
    (IterNorm, Huang et al. 2019; few steps whiten the strong directions fully and the weakest partly),
    then scaled and shifted per channel as BatchNorm is. Per-channel BatchNorm only fixes each channel's
    variance, so channels can all come to carry the same signal: in the demo's G every temporal block's
    sample variation fell to one or two directions within 50 iterations (docs/learning.md). In eval mode
    the running mean and whitening matrix make it a fixed affine map, as BatchNorm's running statistics do,
    so clips do not depend on their batch and chunked synthesis stays exact."""

    def __init__(self, channels: int, group: int = 16, iterations: int = 5, momentum: float = 0.1,
                 eps: float = 1e-5):
        super().__init__()
        self.group = math.gcd(channels, group)
        self.iterations, self.momentum, self.eps = iterations, momentum, eps
        groups = channels // self.group
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))
        self.register_buffer("running_mean", torch.zeros(groups, self.group, 1))
        self.register_buffer("running_whitening", torch.eye(self.group).repeat(groups, 1, 1))

    def _whitening(self, centred: torch.Tensor) -> torch.Tensor:
        eye = torch.eye(self.group, dtype=centred.dtype, device=centred.device)
        cov = centred @ centred.transpose(1, 2) / centred.shape[2] + self.eps * eye
        trace = cov.diagonal(dim1=1, dim2=2).sum(1)[:, None, None]
        p, normed = eye.expand_as(cov), cov / trace  # eigenvalues in (0, 1]: the iteration converges
        for _ in range(self.iterations):
            p = 1.5 * p - 0.5 * p @ p @ p @ normed
        return p / trace.sqrt()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, t, h, w = x.shape
        f = x.transpose(0, 1).reshape(c // self.group, self.group, -1)
        if self.training:
            mean = f.mean(2, keepdim=True)
            whitening = self._whitening(f - mean)
            with torch.no_grad():
                self.running_mean.lerp_(mean, self.momentum)
                self.running_whitening.lerp_(whitening, self.momentum)
        else:
            mean, whitening = self.running_mean, self.running_whitening
        y = (whitening @ (f - mean)).reshape(c, b, t, h, w).transpose(0, 1)
        return y * self.weight[:, None, None, None] + self.bias[:, None, None, None]


def lowpass_fir(taps: int, cutoff: float, window="hann") -> np.ndarray:
    """Windowed-sinc low-pass, ``cutoff`` in cycles per sample (0 < cutoff < 0.5), unit DC gain."""
    return signal.firwin(taps, cutoff * 2.0, window=window).astype(np.float64)


def upsample_time_linear(x: torch.Tensor) -> torch.Tensor:
    """×2 linear upsampling along dim 2 without padding: n samples → 2n-1 (originals plus midpoints)."""
    mid = 0.5 * (x[:, :, :-1] + x[:, :, 1:])
    inter = torch.stack([x[:, :, :-1], mid], dim=3).flatten(2, 3)
    return torch.cat([inter, x[:, :, -1:]], dim=2)


def upsample_space(x: torch.Tensor, height: int, width: int, nearest: bool = False) -> torch.Tensor:
    """×2 bilinear (or nearest) spatial upsampling of [B,C,T,H,W], then centre crop to (height, width)."""
    if nearest:
        x = F.interpolate(x, scale_factor=(1, 2, 2), mode="nearest")
    else:
        x = F.interpolate(x, scale_factor=(1, 2, 2), mode="trilinear", align_corners=False)
    return center_crop(x, height, width)


def center_crop(x: torch.Tensor, height: int, width: int) -> torch.Tensor:
    top = (x.shape[-2] - height) // 2
    left = (x.shape[-1] - width) // 2
    if top < 0 or left < 0:
        raise ValueError(f"cannot crop {tuple(x.shape[-2:])} to {(height, width)}")
    return x[..., top: top + height, left: left + width]


def _along(x: torch.Tensor, dim: int, start: int | None, stop: int | None = None, step: int = 1) -> torch.Tensor:
    return x[(slice(None),) * dim + (slice(start, stop, step),)]


def _fir_down_axis(x: torch.Tensor, dim: int) -> torch.Tensor:
    """y_i = (x_(2i-1) + x_(2i+2)) / 8 + (x_2i + x_(2i+1)) * 3/8 along ``dim`` (zeros outside): n → n // 2."""
    length = x.shape[dim]
    n = length // 2
    even, odd = _along(x, dim, 0, None, 2), _along(x, dim, 1, None, 2)  # views, no copies
    outer = torch.zeros_like(_along(odd, dim, 0, n))
    _along(outer, dim, 0, (length + 1) // 2 - 1).copy_(_along(even, dim, 1, n + 1))  # x_(2n) is past an even end
    _along(outer, dim, 1, n).add_(_along(odd, dim, 0, n - 1))
    return outer.mul_(0.125).add_((_along(even, dim, 0, n) + odd).mul_(0.375))


def _fir_up_axis(g: torch.Tensor, dim: int, length: int) -> torch.Tensor:
    """The adjoint of ``_fir_down_axis`` (what its gradient is): n → ``length``."""
    n = g.shape[dim]
    eighth, three_eighths = g * 0.125, g * 0.375
    shape = list(g.shape)
    shape[dim] = length
    out = torch.empty(shape, dtype=g.dtype, device=g.device)
    even, odd = _along(out, dim, 0, None, 2), _along(out, dim, 1, None, 2)
    _along(even, dim, 0, n).copy_(three_eighths)
    _along(even, dim, 1, n).add_(_along(eighth, dim, 0, n - 1))
    if length % 2:
        _along(even, dim, n, n + 1).copy_(_along(eighth, dim, n - 1, n))
    odd.copy_(three_eighths)
    _along(odd, dim, 0, n - 1).add_(_along(eighth, dim, 1, n))
    return out


class _FirDown(torch.autograd.Function):
    """Forward: the filter axis by axis; backward: its adjoint, ``_FirUp`` (whose own backward is this),
    so R1's double backward stays two cheap passes."""

    @staticmethod
    def forward(ctx, x, dims):
        ctx.dims, ctx.lengths = dims, [x.shape[d] for d in dims]
        for d in dims:
            x = _fir_down_axis(x, d)
        return x

    @staticmethod
    def backward(ctx, grad):
        return _FirUp.apply(grad, ctx.dims, ctx.lengths), None


class _FirUp(torch.autograd.Function):
    @staticmethod
    def forward(ctx, grad, dims, lengths):
        ctx.dims = dims
        for d, length in zip(reversed(dims), reversed(lengths)):
            grad = _fir_up_axis(grad, d, length)
        return grad

    @staticmethod
    def backward(ctx, grad):
        return _FirDown.apply(grad, ctx.dims), None, None


def downsample_fir(x: torch.Tensor, time: bool) -> torch.Tensor:
    """×2 downsampling of [B,C,T,H,W] in space (and time if asked) with the separable [1,3,3,1]/8 FIR
    (zero padding 1, stride 2: n → n // 2 per axis).

    Even and odd samples as strided views, one axis at a time, with the adjoint written out as the
    backward: a depthwise conv3d's backward was about half of D's forward+backward at the probe's widths
    on CPU, and autograd's own backward of the strided slices (zero-filling and scattering four padded
    copies per axis) was about 17 % of a demo iteration; this one is 2.3x faster on D's first-block input
    (25.6 -> 11.2 ms forward+backward, docs/learning.md, session 25) and gives
    the same values to the bit, forward, backward and double backward (torch profiler and
    ``tests/test_models.py``).
    """
    return _FirDown.apply(x, (2, 3, 4) if time else (3, 4))
