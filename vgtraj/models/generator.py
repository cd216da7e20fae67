"""LongVideoGAN-style low-resolution generator whose spatial plan follows the configured H×W.

Time: filtered noise → per-frame mapping → w at every block's rate (low-pass + ×2 down, repeated) →
six temporal residual blocks from 1/32 of the frame rate up to the full rate (×2 linear upsampling
after each but the last) → four per-frame blocks → RGB. Every temporal operation is 'valid', so the
network is fully convolutional in time: the frames [a, a+T) depend only on noise near them, which is
what makes chunked synthesis of long videos exact. Time positions are tracked in output frames: level j
holds samples at multiples of 2**j, and each level's needed range is derived back from the output frames.

Space: a base grid of ceil(H/16) × ceil(W/16) doubled four times, each doubling followed by a centre
crop to ceil(H / 2**k) × ceil(W / 2**k), so any H×W (portrait or landscape) comes out exactly. As in the
reference (36×64: 3×4 → 5×8 → 9×16 → 18×32 → 36×64), temporal blocks T1 and T3 double space, so one
temporal block works on the coarsest grid, two on the next and three at 1/4 of the frame size, where
the motion of small objects is drawn; per-frame blocks F0 and F2 do the last two doublings.

Residual blocks follow the reference order: conv0 + bias + leaky ReLU, conv1 (linear, no bias), a 1×1
skip, sum × √0.5, then upsampling, then bias + leaky ReLU and a clamp at ±256. Every modulated conv
normalises its input by a running magnitude EMA (``ModConv3d``).

``synthesis="batchnorm"`` is a measured deviation for short CPU runs: the same time and space plan, but w
is projected onto every cell of the base grid at the top level's rate, every block adds a per-channel
bias from w at its own rate, and the blocks are plain convs with BatchNorm and leaky ReLU, nearest ×2 in
space, a linear 1×1 conv out (``PlainBlock``). On the toy probe it draws a crisp, centred, car-sized ego
within a few hundred iterations, which the modulated network never did in 1,500; alone it collapses onto
one sample, with ``model.mode_seeking`` it stays diverse. A tanh output drew almost no lanes: once white,
a background pixel sat at tanh's flat end (median pre-activation 2.3, gradient 0.04), so it hardly moved
towards the lane grey (docs/learning.md). In eval mode BatchNorm is a fixed per-channel
affine map, so clips do not depend on their batch and chunked synthesis stays exact.

``local_noise`` (off by default, as in the reference) feeds that many slowly varying noise maps
(``LocalNoise``) into temporal block ``local_noise_block`` beside its input, on that block's grid (T4 at
1/4 of the frame size in the default plan); their white noise rides in G's noise as extra channels.

``head="layered"`` (``rgb`` by default, as in the reference) has the last 1×1 conv draw the palette's
ground colours, an agent layer in flat colours from the agent band and the palette's signal colours, in
place of free RGB (``LayeredFrames``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from vgtraj.errors import VgtrajError
from vgtraj.models.layered import CHANNELS as LAYERED_CHANNELS
from vgtraj.models.layered import DECODES, LayeredFrames
from vgtraj.models.layers import (
    LRELU_SLOPE,
    EqConv3d,
    EqLinear,
    GroupWhitening,
    ModConv3d,
    activate,
    conv_layout,
    lowpass_fir,
    upsample_space,
    upsample_time_linear,
)
from vgtraj.models.noise import LocalNoise, TemporalNoise

# the batchnorm synthesis's normalisations: (input projection and temporal blocks, per-frame blocks)
NORMS = {"batch": (nn.BatchNorm3d, nn.BatchNorm3d), "whiten": (GroupWhitening, GroupWhitening),
         "whiten_temporal": (GroupWhitening, nn.BatchNorm3d)}
Range = tuple[int, int]  # inclusive first and last position, in output frames
SQRT_HALF = 1 / math.sqrt(2)


def spatial_plan(height: int, width: int, doublings: int = 4) -> list[tuple[int, int]]:
    """Grid sizes from the base to H×W: each is the next one halved and rounded up."""
    return [(math.ceil(height / 2**k), math.ceil(width / 2**k)) for k in range(doublings, -1, -1)]


def block_ranges(num_frames: int, levels: int) -> list[Range]:
    """Input range of the temporal block at each level (0 = full rate) for output frames [0, T).

    A block loses 2 samples per side (two valid 3-tap convs); the level above must cover its input
    once ×2 upsampled, on its own grid of multiples of 2**(j+1).
    """
    need_lo, need_hi = 0, num_frames - 1
    ranges = []
    for j in range(levels):
        s = 2**j
        lo = (need_lo // s) * s - 2 * s
        hi = -(-need_hi // s) * s + 2 * s
        ranges.append((lo, hi))
        need_lo, need_hi = lo, hi
    return ranges


def w_ranges(blocks: list[Range], half_taps: int) -> list[Range]:
    """Range of w to compute at each level: the block's own needs plus the filter support of the
    level above (w_{j+1} = low-pass of w_j sampled at every other position)."""
    out = [blocks[-1]]
    for j in range(len(blocks) - 2, -1, -1):
        s = 2**j
        above = out[0]
        out.insert(0, (min(blocks[j][0], above[0] - half_taps * s), max(blocks[j][1], above[1] + half_taps * s)))
    return out


class SynthesisBlock(nn.Module):
    """Residual block of two modulated (kt×3×3) convs, valid in time, then an optional spatial ×2.

    ``forward`` returns the pre-activation sum (upsampled); ``finish`` adds the bias and applies the
    activation and clamp, so the caller can upsample in time in between, as the reference does.
    """

    def __init__(self, cin: int, cout: int, w_dim: int, kt: int, size: tuple[int, int] | None,
                 clamp: float | None = 256.0, magnitude_beta: float | None = 0.999):
        super().__init__()
        self.size = size  # target H×W after the spatial ×2, or None
        self.kt = kt
        self.conv0 = ModConv3d(cin, cout, w_dim, (kt, 3, 3), magnitude_beta=magnitude_beta)
        self.conv1 = ModConv3d(cout, cout, w_dim, (kt, 3, 3), activation="linear", bias=False,
                               magnitude_beta=magnitude_beta)
        self.skip = EqConv3d(cin, cout, (1, 1, 1), bias=False)
        self.bias = nn.Parameter(torch.zeros(cout))
        self.clamp = clamp

    def forward(self, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        c = self.kt // 2
        y = self.conv1(self.conv0(x, w), w[:, :, c: w.shape[2] - c])
        x = (y + self.skip(x[:, :, 2 * c: x.shape[2] - 2 * c])) * SQRT_HALF
        return upsample_space(x, *self.size) if self.size is not None else x

    def finish(self, x: torch.Tensor) -> torch.Tensor:
        x = activate(x + self.bias.to(x.dtype)[None, :, None, None, None], "lrelu")
        return x.clamp(-self.clamp, self.clamp) if self.clamp is not None else x


class PlainBlock(nn.Module):
    """The ``batchnorm`` synthesis's block: two plain (kt×3×3) convs, valid in time, each followed by
    BatchNorm (the first also by a per-channel bias from w at the block's rate, then leaky ReLU), then an
    optional nearest spatial ×2. Same interface as ``SynthesisBlock``; ``finish`` applies the second
    activation. The w bias starts at zero, so at initialisation only the input projection sees w.
    ``norm`` builds the two normalisations from a channel count (BatchNorm, or ``GroupWhitening``)."""

    def __init__(self, cin: int, cout: int, w_dim: int, kt: int, size: tuple[int, int] | None,
                 norm=nn.BatchNorm3d):
        super().__init__()
        self.size = size
        self.kt = kt
        self.conv0 = nn.Conv3d(cin, cout, (kt, 3, 3), padding=(0, 1, 1))
        self.norm0 = norm(cout)
        self.w_bias = nn.Linear(w_dim, cout)
        nn.init.zeros_(self.w_bias.weight)
        nn.init.zeros_(self.w_bias.bias)
        self.conv1 = nn.Conv3d(cout, cout, (kt, 3, 3), padding=(0, 1, 1))
        self.norm1 = norm(cout)

    def forward(self, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        c = self.kt // 2
        bias = self.w_bias(w[:, :, c: w.shape[2] - c].transpose(1, 2)).transpose(1, 2)[..., None, None]
        x = F.leaky_relu(self.norm0(self.conv0(conv_layout(x, self.training))) + bias, LRELU_SLOPE)
        x = self.norm1(self.conv1(x))
        return upsample_space(x, *self.size, nearest=True) if self.size is not None else x

    def finish(self, x: torch.Tensor) -> torch.Tensor:
        return F.leaky_relu(x, LRELU_SLOPE)


class Generator(nn.Module):
    """Video generator: ``G(G.make_noise(B, T))`` → [B, 3, T, H, W] in roughly [-1, 1].

    ``min_period``/``max_period`` set the noise filter bank (shorten them for fast CPU tests: the
    noise padding is about the longest period). ``temporal_channels``/``frame_channels`` are the
    full-width output channels of the temporal and per-frame blocks, scaled by ``width_mult``;
    ``temporal_up``/``frame_up`` name the blocks that double space (the reference's T1, T3, F0, F2).
    ``norm`` (``batchnorm`` synthesis only): ``batch``, per-channel BatchNorm; ``whiten``, which also
    decorrelates channels (``GroupWhitening``); or ``whiten_temporal``, whitening up to the last temporal
    block and BatchNorm in the per-frame blocks (docs/learning.md has the three measured on the demo).
    ``output_clamp`` clips the clips to the pixel range [-1, 1] on the way out but passes gradients
    through as if it did not: real clips never leave that range, so without it D can tell a fake by a
    pixel a little past white, and G has to hold the background exactly at the edge. ``local_noise``
    maps of noise smoothed over ``local_noise_sigma`` frames enter temporal block ``local_noise_block``
    (module docstring); G's noise then has ``z_channels`` channels, ``noise_channels`` of them temporal.
    ``head="layered"`` draws frames through ``LayeredFrames(head_sigma, head_hard, head_colours, head_gain,
    head_ground_bias)``; ``head_decode="argmax"`` has ``synthesize_chunks`` (every sample: generation,
    training previews, scene evaluation) paint each pixel in its most likely ground, layer and signal, as
    the renderer draws one layer per pixel, while the training forward that D and the pulls see stays
    the soft blend (``head_hard`` makes that one crisp too).
    """

    def __init__(self, height: int = 96, width: int = 54, width_mult: float = 1.0, noise_channels: int = 8,
                 filters_per_channel: int = 128, w_dim: int = 1024, mapping_layers: int = 2,
                 min_period=(40.0, 90.0), max_period=(1500.0, 3600.0),
                 temporal_channels=(512, 512, 512, 512, 256, 256), frame_channels=(128, 128, 64, 64),
                 temporal_up=(1, 3), frame_up=(0, 2), input_channels: int | None = None,
                 w_filter_taps: int = 13, mapping_lr_mul: float = 0.01, rgb_gain: float = 0.25,
                 magnitude_beta: float | None = 0.999, clamp: float | None = 256.0,
                 rgb_offset: tuple[float, float, float] | None = None, synthesis: str = "modulated",
                 output_clamp: bool = False, norm: str = "batch", local_noise: int = 0,
                 local_noise_block: int = 4, local_noise_sigma: float = 16.0, head: str = "rgb",
                 head_sigma: float = 1.5, head_hard: bool = False, head_colours: dict | None = None,
                 head_gain: float = 8.0, head_ground_bias: float = 4.0, head_decode: str = "soft"):
        super().__init__()
        if synthesis not in ("modulated", "batchnorm"):
            raise VgtrajError(f"generator synthesis must be 'modulated' or 'batchnorm', got {synthesis!r}")
        if norm not in NORMS:
            raise VgtrajError(f"generator norm must be one of {sorted(NORMS)}, got {norm!r}")
        self.synthesis = synthesis
        self.norm = norm
        if head not in ("rgb", "layered"):
            raise VgtrajError(f"generator head must be 'rgb' or 'layered', got {head!r}")
        self.layered = (LayeredFrames(head_sigma, head_hard, head_colours, head_gain, head_ground_bias)
                        if head == "layered" else None)
        if head_decode not in DECODES or (head_decode == "argmax" and self.layered is None):
            raise VgtrajError(f"generator head_decode must be 'soft' or 'argmax' (argmax needs head layered), "
                              f"got {head_decode!r} with head {head!r}")
        self.decode_samples = head_decode == "argmax"
        out_channels = 3 if self.layered is None else LAYERED_CHANNELS
        self.output_clamp = output_clamp
        if height < 1 or width < 1:
            raise VgtrajError(f"generator size must be positive, got {height}x{width}")
        if w_filter_taps % 2 == 0:
            raise ValueError("w_filter_taps must be odd so every level stays on the frame grid")
        self.height, self.width, self.w_dim = height, width, w_dim
        self.levels = len(temporal_channels)
        self.temporal_stride = 2 ** (self.levels - 1)
        self.rgb_gain = rgb_gain
        # The colour every pixel starts from. BEV frames are mostly background (white = +1 in G's [-1, 1]),
        # and Adam moves a bias by about lr per step: from 0, toRGB's bias needs thousands of steps just to
        # whiten the canvas (`vgtraj bench capacity` stalled at the mean image). Starting from the
        # background, G only has to paint what differs from it.
        offset = torch.tensor(rgb_offset or (0.0, 0.0, 0.0), dtype=torch.float32)
        if self.layered is not None:  # the layered head's logits start at 0 (its own biases set the background)
            offset = torch.zeros(LAYERED_CHANNELS)
        self.register_buffer("rgb_offset", offset, persistent=False)
        ch = [max(1, round(c * width_mult)) for c in temporal_channels]
        fch = [max(1, round(c * width_mult)) for c in frame_channels]
        cin0 = max(1, round((input_channels or temporal_channels[0]) * width_mult))

        self.noise = TemporalNoise(noise_channels, filters_per_channel, min_period, max_period)
        self.noise_channels = noise_channels
        dims = [self.noise.out_channels] + [w_dim] * mapping_layers
        self.mapping = nn.Sequential(*[EqLinear(a, b, lr_mul=mapping_lr_mul, activation="lrelu")
                                       for a, b in zip(dims[:-1], dims[1:])])
        kaiser = lowpass_fir(w_filter_taps, 0.25, window=("kaiser", 8.0))
        self.register_buffer("w_filter", torch.tensor(kaiser, dtype=torch.float32), persistent=False)
        self.w_half_taps = w_filter_taps // 2

        ups = [("T", k) for k in sorted(temporal_up)] + [("F", k) for k in sorted(frame_up)]
        if any(not 0 <= k < (self.levels if kind == "T" else len(fch)) for kind, k in ups):
            raise VgtrajError(f"temporal_up {temporal_up} / frame_up {frame_up} name blocks that do not exist")
        self.sizes = spatial_plan(height, width, len(ups))
        targets = dict(zip(ups, self.sizes[1:]))
        if local_noise < 0 or (local_noise and not 0 <= local_noise_block < self.levels):
            raise VgtrajError(f"local_noise {local_noise} must be >= 0 and local_noise_block {local_noise_block} "
                              f"a temporal block (0..{self.levels - 1})")
        self.local_noise_block = local_noise_block if local_noise else None
        extra = [local_noise if k == self.local_noise_block else 0 for k in range(self.levels)]

        if synthesis == "batchnorm":
            self._plain_layers(w_dim, cin0, ch, fch, targets, extra, out_channels)
        else:
            self.const = nn.Parameter(torch.randn(cin0, *self.sizes[0]))
            self.project = EqLinear(w_dim, cin0)
            block = dict(w_dim=w_dim, clamp=clamp, magnitude_beta=magnitude_beta)
            self.temporal_blocks = nn.ModuleList(
                SynthesisBlock(a + extra[k], b, kt=3, size=targets.get(("T", k)), **block)
                for k, (a, b) in enumerate(zip([cin0] + ch[:-1], ch)))
            self.frame_blocks = nn.ModuleList(
                SynthesisBlock(a, b, kt=1, size=targets.get(("F", k)), **block)
                for k, (a, b) in enumerate(zip([ch[-1]] + fch[:-1], fch)))
            self.to_rgb = ModConv3d(fch[-1], out_channels, w_dim, (1, 1, 1), demodulate=False,
                                    activation="linear", magnitude_beta=magnitude_beta)

        if self.layered is not None:  # the head's gained channels start where an ungained head would
            with torch.no_grad():
                self.to_rgb.weight.div_(self.layered.gain)
        # Noise bookkeeping: noise index = frame + pad_left; the right margin depends on T mod stride.
        self._pad_left = -self._w_plan(self.temporal_stride)[0][0][0] + (self.noise.length - 1) // 2
        self.num_extra_noise_frames = max(
            self._noise_needed(t) - t for t in range(self.temporal_stride, 2 * self.temporal_stride))
        self.local = None
        if local_noise:  # the Gaussian stays inside the noise the temporal filters need: no extra frames
            grid = self.sizes[sum(1 for k in temporal_up if k < local_noise_block)]
            self.local = LocalNoise(local_noise, grid, local_noise_sigma, (self.noise.length - 1) // 2)
        self.z_channels = noise_channels + (self.local.z_channels if self.local is not None else 0)

    def _plain_layers(self, w_dim: int, cin0: int, ch: list[int], fch: list[int], targets: dict,
                      extra: list[int], out_channels: int) -> None:
        """The ``batchnorm`` synthesis (see the module docstring): w → every cell of the base grid, plain
        conv + BatchNorm + leaky-ReLU blocks on the same time and space plan, a linear 1×1 conv out."""
        h0, w0 = self.sizes[0]
        self.project = nn.Linear(w_dim, cin0 * h0 * w0)
        temporal_norm, frame_norm = NORMS[self.norm]
        self.project_norm = temporal_norm(cin0)
        self.temporal_blocks = nn.ModuleList(
            PlainBlock(a + extra[k], b, w_dim, kt=3, size=targets.get(("T", k)), norm=temporal_norm)
            for k, (a, b) in enumerate(zip([cin0] + ch[:-1], ch)))
        self.frame_blocks = nn.ModuleList(PlainBlock(a, b, w_dim, kt=1, size=targets.get(("F", k)), norm=frame_norm)
                                          for k, (a, b) in enumerate(zip([ch[-1]] + fch[:-1], fch)))
        self.to_rgb = nn.Conv3d(fch[-1], out_channels, (1, 1, 1))
        with torch.no_grad():  # start from the background colour, as rgb_offset does for the modulated head
            self.to_rgb.bias.copy_(self.rgb_offset)

    # ---- time bookkeeping -------------------------------------------------------------------------
    def _w_plan(self, num_frames: int) -> tuple[list[Range], list[Range]]:
        blocks = block_ranges(num_frames, self.levels)
        return w_ranges(blocks, self.w_half_taps), blocks

    def _noise_needed(self, num_frames: int) -> int:
        w0 = self._w_plan(num_frames)[0][0]
        return w0[1] - w0[0] + self.noise.length

    def num_frames_for(self, z: torch.Tensor) -> int:
        if z.ndim != 3 or z.shape[1] != self.z_channels:
            raise VgtrajError(f"noise must be [batch, {self.z_channels}, frames], got {tuple(z.shape)}")
        num_frames = z.shape[2] - self.num_extra_noise_frames
        if num_frames < 1:
            raise VgtrajError(f"noise has {z.shape[2]} frames; at least {self.num_extra_noise_frames + 1} "
                              "are needed (use G.make_noise)")
        return num_frames

    def make_noise(self, batch: int, num_frames: int, generator: torch.Generator | None = None,
                   device=None) -> torch.Tensor:
        """White noise for ``num_frames`` output frames (drawn on the generator's device, then moved)."""
        draw_device = generator.device if generator is not None else device
        shape = (batch, self.z_channels, num_frames + self.num_extra_noise_frames)
        return torch.randn(shape, generator=generator, device=draw_device).to(device or draw_device)

    # ---- network ----------------------------------------------------------------------------------
    def _w_pyramid(self, z: torch.Tensor, num_frames: int) -> tuple[list[torch.Tensor], list[Range]]:
        """w at every level over the ranges the synthesis of frames [0, T) needs."""
        wr, _ = self._w_plan(num_frames)
        feats = self.noise(z[:, : self.noise_channels, : self._noise_needed(num_frames)])  # [B, K, frames of wr[0]]
        x = feats.transpose(1, 2)
        x = x * torch.rsqrt(x.square().mean(dim=2, keepdim=True) + 1e-8)
        ws = [self.mapping(x).transpose(1, 2)]  # [B, w_dim, n0]
        kernel = self.w_filter.to(ws[0].dtype)[None, None].expand(self.w_dim, 1, -1)
        for j in range(self.levels - 1):
            s = 2**j
            first = (wr[j + 1][0] - self.w_half_taps * s - wr[j][0]) // s
            count = (wr[j + 1][1] - wr[j + 1][0]) // (2 * s) + 1
            down = nn.functional.conv1d(ws[j][:, :, first:], kernel, stride=2, groups=self.w_dim)
            ws.append(down[:, :, :count])
        return ws, wr

    def _synthesize(self, ws: list[torch.Tensor], wr: list[Range], start: int, num_frames: int,
                    z: torch.Tensor, categories: bool = False, decode: bool = False):
        """Frames [start, start+T) from a w pyramid and G's noise ``z`` (whose local channels, if any, feed
        the local maps; noise index = frame + ``_pad_left``); ``start`` must be a multiple of the temporal
        stride. With ``categories``, (frames, the layered head's ``log_categories``); with ``decode``, the
        layered head paints each pixel in its most likely layer."""
        if (categories or decode) and self.layered is None:
            raise VgtrajError("pixel categories and decoded frames come from the layered head: set "
                              "generator.head layered")
        blocks = [(lo + start, hi + start) for lo, hi in block_ranges(num_frames, self.levels)]

        def w_at(j: int, lo: int, hi: int) -> torch.Tensor:
            s = 2**j
            first = (lo - wr[j][0]) // s
            return ws[j][:, :, first: first + (hi - lo) // s + 1]

        top = self.levels - 1
        w_top = w_at(top, *blocks[top])
        if self.synthesis == "batchnorm":
            b, _, t = w_top.shape
            x = self.project(w_top.transpose(1, 2)).reshape(b, t, -1, *self.sizes[0]).transpose(1, 2)
            x = F.leaky_relu(self.project_norm(x), LRELU_SLOPE)
        else:
            x = self.const[None, :, None] + self.project(w_top.transpose(1, 2)).transpose(1, 2)[..., None, None]
            x = x * SQRT_HALF
        for k, block in enumerate(self.temporal_blocks):
            j = top - k
            lo, hi = blocks[j]
            if k == self.local_noise_block:
                centres = torch.arange(lo, hi + 1, 2**j, device=x.device) + self._pad_left
                x = torch.cat([x, self.local(z[:, self.noise_channels:], centres).to(x.dtype)], dim=1)
            x = block(x, w_at(j, lo, hi))
            if j > 0:  # ×2 in time, then keep exactly the range the next level needs
                half = 2 ** (j - 1)
                nlo, nhi = blocks[j - 1]
                first = (nlo - (lo + 2 * 2**j)) // half
                x = upsample_time_linear(x)[:, :, first: first + (nhi - nlo) // half + 1]
            x = block.finish(x)
        w_frames = w_at(0, start, start + num_frames - 1)
        for block in self.frame_blocks:
            x = block.finish(block(x, w_frames))
        if self.synthesis == "batchnorm":
            rgb = self.to_rgb(x)
        else:
            rgb = self.to_rgb(x, w_frames) * self.rgb_gain + self.rgb_offset.to(x.dtype)[None, :, None, None, None]
        out = rgb
        if self.layered is not None:
            rgb = self.layered(out, decode)
        if self.output_clamp:  # [-1, 1] forward, identity backward (straight through)
            rgb = rgb + (rgb.clamp(-1.0, 1.0) - rgb).detach()
        return (rgb, self.layered.log_categories(out)) if categories else rgb

    def forward(self, z: torch.Tensor, categories: bool = False, decode: bool = False):
        """z [B, z_channels, T + num_extra_noise_frames] → video [B, 3, T, H, W]; with ``categories`` (the
        layered head only), (video, each pixel's category log-probabilities [B, 7, T, H, W]); with
        ``decode`` (layered only), the video as ``synthesize_chunks`` draws samples under ``head_decode
        argmax``."""
        num_frames = self.num_frames_for(z)
        ws, wr = self._w_pyramid(z, num_frames)
        return self._synthesize(ws, wr, 0, num_frames, z, categories, decode)

    def synthesize_chunks(self, z: torch.Tensor, chunk_frames: int = 256) -> Iterator[torch.Tensor]:
        """G(z) in pieces of ≈chunk_frames (rounded to the temporal stride), memory bounded by the chunk.

        The w pyramid (w_dim floats per frame) is computed once; each chunk recomputes only the
        synthesis over its own receptive field, so the concatenation equals G(z), or under ``head_decode
        argmax`` G(z, decode=True): the samples, where training's forward stays soft.
        """
        num_frames = self.num_frames_for(z)
        ws, wr = self._w_pyramid(z, num_frames)
        step = max(self.temporal_stride, chunk_frames // self.temporal_stride * self.temporal_stride)
        for start in range(0, num_frames, step):
            yield self._synthesize(ws, wr, start, min(step, num_frames - start), z, decode=self.decode_samples)


def videos_to_uint8(video: torch.Tensor) -> torch.Tensor:
    """Generator output in [-1,1] (any layout) -> uint8, rounded: the one mapping from G to pixels."""
    return ((video.detach().float() + 1.0) * 127.5).round().clamp(0, 255).to(torch.uint8)


def uint8_to_pixels(pixels: torch.Tensor) -> torch.Tensor:
    """uint8 pixels (any layout) -> float in [-1,1]: the inverse of :func:`videos_to_uint8`."""
    return pixels.float() / 127.5 - 1.0


def uint8_to_videos(clips) -> torch.Tensor:
    """uint8 clips [B,T,H,W,3] (numpy) -> float videos [B,3,T,H,W] in [-1,1], as G's output and D's
    input are laid out."""
    return uint8_to_pixels(torch.from_numpy(np.ascontiguousarray(clips)).permute(0, 4, 1, 2, 3))
