"""Filtered noise: the generator's sources of randomness.

``TemporalNoise``: a few channels of white Gaussian noise at the output frame rate are each low-pass filtered by a bank
of windowed-sinc FIR filters whose cut-off periods are log-spaced (tens of frames up to thousands), so
every frame gets a vector of slowly varying, unit-variance features; long and short time scales are
both present and a video of any length is just a longer noise sequence. Convolution is 'valid'.

``LocalNoise`` (optional, off in the reference network): slowly varying noise maps on one block's grid,
so that a cell can make a decision of its own (is an agent here?) by a rule every cell shares.
"""

from __future__ import annotations

import numpy as np
import scipy.fft
import torch
from torch import nn

from vgtraj.models.layers import lowpass_fir


def _as_range(value) -> tuple[float, float]:
    if isinstance(value, (int, float)):
        return float(value), float(value)
    lo, hi = value
    return float(lo), float(hi)


def _log_spaced(lo: float, hi: float, n: int) -> np.ndarray:
    return np.geomspace(lo, hi, n) if n > 1 else np.array([lo])


class TemporalNoise(nn.Module):
    """channels × filters_per_channel filters; channel c's periods span min_period[c]..max_period[c].

    ``min_period``/``max_period`` are (first channel, last channel) pairs, log-interpolated across
    channels so each channel covers a slightly different band (a scalar means all channels alike).
    Each filter is ``taps_per_period × period`` taps long (odd) and scaled to unit L2 norm, so its
    output from unit white noise has unit variance.
    """

    def __init__(self, channels: int = 8, filters_per_channel: int = 128, min_period=(40.0, 90.0),
                 max_period=(1500.0, 3600.0), taps_per_period: float = 1.0, window="hann"):
        super().__init__()
        lo, hi = _as_range(min_period), _as_range(max_period)
        if min(lo) <= 2.5:
            raise ValueError(f"min_period must exceed 2.5 frames (Nyquist), got {min_period}")
        if max(lo) > min(hi):
            raise ValueError(f"min_period {min_period} must not exceed max_period {max_period}")
        lows, highs = _log_spaced(*lo, channels), _log_spaced(*hi, channels)
        periods = np.stack([_log_spaced(lows[c], highs[c], filters_per_channel) for c in range(channels)])
        lengths = np.maximum(3, np.round(periods * taps_per_period).astype(int) | 1)  # odd, ≥ 3
        length = int(lengths.max())
        bank = np.zeros((channels * filters_per_channel, length))
        for i, (period, taps) in enumerate(zip(periods.ravel(), lengths.ravel())):
            h = lowpass_fir(int(taps), 1.0 / period, window=window)
            start = (length - taps) // 2  # centred, so every filter has the same delay
            bank[i, start: start + taps] = h / np.linalg.norm(h)
        self.register_buffer("bank", torch.from_numpy(bank).float(), persistent=False)
        self.channels = channels
        self.filters_per_channel = filters_per_channel
        self.periods = periods

    @property
    def length(self) -> int:
        """Taps of the longest filter: the valid convolution shortens the sequence by length - 1."""
        return int(self.bank.shape[1])

    @property
    def out_channels(self) -> int:
        return int(self.bank.shape[0])

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """z [B, channels, N] → [B, channels × filters, N - length + 1] (FFT convolution, float32)."""
        n_in = z.shape[-1]
        n_out = n_in - self.length + 1
        if n_out < 1:
            raise ValueError(f"noise has {n_in} frames, the filters need at least {self.length}")
        n_fft = scipy.fft.next_fast_len(n_in, real=True)  # circular wrap only touches the invalid head
        zf = torch.fft.rfft(z.float(), n=n_fft)  # [B,C,F]
        hf = torch.fft.rfft(self.bank, n=n_fft).view(self.channels, self.filters_per_channel, -1)
        y = torch.fft.irfft(zf[:, :, None] * hf[None], n=n_fft)  # [B,C,K,n_fft]
        y = y[..., self.length - 1: n_in]
        return y.reshape(z.shape[0], self.out_channels, n_out)


class LocalNoise(nn.Module):
    """``channels`` noise maps on a ``grid`` (h, w): each cell's sequence is white noise low-passed by a
    Gaussian of ``sigma`` frames (at most ``max_half`` taps each side, unit L2 norm, so unit variance).

    The reference network draws every frame from one global w, so the place of each agent is a function
    of w that every cell has to learn on its own; a local map lets one convolution decide for all cells.
    Its input is part of G's noise (``z_channels`` extra channels), so the maps of a clip are as
    reproducible, and as exact under chunked synthesis, as the rest of it.
    """

    def __init__(self, channels: int, grid: tuple[int, int], sigma: float, max_half: int):
        super().__init__()
        if channels < 1 or sigma <= 0:
            raise ValueError(f"local noise needs channels >= 1 and sigma > 0, got {channels} and {sigma}")
        self.channels, self.grid = int(channels), (int(grid[0]), int(grid[1]))
        self.half = max(0, min(int(round(3 * sigma)), int(max_half)))
        t = torch.arange(-self.half, self.half + 1, dtype=torch.float32)
        taps = torch.exp(-t.square() / (2 * float(sigma) ** 2))
        self.register_buffer("taps", taps / taps.square().sum().sqrt(), persistent=False)

    @property
    def z_channels(self) -> int:
        return self.channels * self.grid[0] * self.grid[1]

    def forward(self, z: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
        """The maps at noise positions ``centres`` (each at least ``half`` from either end of z [B,
        z_channels, N]) → [B, channels, len(centres), h, w]. Only the windows asked for are filtered: a
        block needs a few positions, G's noise is hundreds of frames long."""
        windows = z.unfold(2, 2 * self.half + 1, 1)[:, :, centres - self.half]  # [B, z_channels, t, taps]
        picked = windows @ self.taps.to(z.dtype)
        return picked.reshape(picked.shape[0], self.channels, *self.grid, -1).permute(0, 1, 4, 2, 3)
