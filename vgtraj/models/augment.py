"""Differentiable augmentation of every discriminator input (DiffAugment-style, extended to time).

One random draw per clip, shared by all its frames, so augmentation never adds flicker the
discriminator could use. Everything is built from gathers and arithmetic on the input, so gradients
(and the R1 penalty) pass through. Flipping is off by default: a mirrored BEV clip drives on the
other side of the road.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class AugmentConfig:
    color: bool = True  # brightness, saturation, contrast
    translation: float = 0.125  # max shift as a fraction of the long edge (0 = off)
    cutout: float = 0.5  # cut-out rectangle side as a fraction of H and W (0 = off)
    time_stretch: bool = True  # speed × 2^U(-1,1), then crop / edge-pad back to the clip length
    flip: bool = False  # horizontal flip with p = 0.5 (mirrors the driving side!)


def _rand(batch: int, generator: torch.Generator | None, like: torch.Tensor) -> torch.Tensor:
    """U(0,1) per clip, drawn on the generator's device (CPU generators work for GPU tensors)."""
    device = generator.device if generator is not None else like.device
    return torch.rand(batch, generator=generator, device=device).to(device=like.device, dtype=like.dtype)


def _per_clip(v: torch.Tensor) -> torch.Tensor:
    return v.view(-1, 1, 1, 1, 1)


def augment_color(x: torch.Tensor, generator=None) -> torch.Tensor:
    b = x.shape[0]
    x = x + _per_clip(_rand(b, generator, x) - 0.5)
    mean = x.mean(dim=1, keepdim=True)
    x = (x - mean) * _per_clip(_rand(b, generator, x) * 2.0) + mean
    mean = x.mean(dim=(1, 2, 3, 4), keepdim=True)
    return (x - mean) * _per_clip(_rand(b, generator, x) + 0.5) + mean


def _integer_offsets(b: int, limit: int, generator, like: torch.Tensor) -> torch.Tensor:
    """Uniform integers in [-limit, limit] per clip."""
    u = _rand(b, generator, like).float()
    return (u * (2 * limit + 1)).long().clamp(max=2 * limit) - limit


def augment_translation(x: torch.Tensor, ratio: float, generator=None) -> torch.Tensor:
    """Shift each clip by up to ratio × long edge in rows and columns; uncovered pixels become 0."""
    b, _, _, h, w = x.shape
    limit = int(ratio * max(h, w) + 0.5)
    if limit == 0:
        return x
    dy, dx = _integer_offsets(b, limit, generator, x), _integer_offsets(b, limit, generator, x)
    rows = torch.arange(h, device=x.device)[None] - dy[:, None]  # source row of every output row
    cols = torch.arange(w, device=x.device)[None] - dx[:, None]
    padded = torch.nn.functional.pad(x, (1, 1, 1, 1))  # index 0 and -1 hold zeros
    rows = (rows + 1).clamp(0, h + 1)
    cols = (cols + 1).clamp(0, w + 1)
    batch = torch.arange(b, device=x.device)
    out = padded[batch[:, None, None], :, :, rows[:, :, None], cols[:, None, :]]  # [B,H,W,C,T]
    return out.permute(0, 3, 4, 1, 2)


def augment_cutout(x: torch.Tensor, ratio: float, generator=None) -> torch.Tensor:
    """Zero one rectangle (ratio × H by ratio × W) per clip, same place in every frame."""
    b, _, _, h, w = x.shape
    ch, cw = int(h * ratio + 0.5), int(w * ratio + 0.5)
    if ch == 0 or cw == 0:
        return x
    cy = (_rand(b, generator, x).float() * (h + 1 - ch % 2)).long()
    cx = (_rand(b, generator, x).float() * (w + 1 - cw % 2)).long()
    r = torch.arange(h, device=x.device)[None]
    c = torch.arange(w, device=x.device)[None]
    in_r = (r >= (cy - ch // 2)[:, None]) & (r < (cy - ch // 2 + ch)[:, None])
    in_c = (c >= (cx - cw // 2)[:, None]) & (c < (cx - cw // 2 + cw)[:, None])
    keep = ~(in_r[:, :, None] & in_c[:, None, :])
    return x * keep[:, None, None].to(x.dtype)


def augment_time_stretch(x: torch.Tensor, generator=None) -> torch.Tensor:
    """Play each clip at speed 2^U(-1,1) (linear interpolation between frames), at a random offset;
    frames before the start or after the end repeat the first or last frame."""
    b, _, t = x.shape[:3]
    speed = torch.pow(2.0, _rand(b, generator, x).float() * 2.0 - 1.0)  # source frames per output frame
    span = (t - 1) * speed  # source frames the output covers
    offset = _rand(b, generator, x).float() * ((t - 1) - span)  # negative when the clip runs out
    src = (offset[:, None] + torch.arange(t, device=x.device)[None] * speed[:, None]).clamp(0, t - 1)
    lo = src.floor().long().clamp(max=t - 1)
    hi = (lo + 1).clamp(max=t - 1)
    frac = (src - lo.float()).to(x.dtype)
    shape = (b, 1, t, 1, 1)

    def take(idx: torch.Tensor) -> torch.Tensor:
        return x.gather(2, idx.view(shape).expand(-1, x.shape[1], -1, x.shape[3], x.shape[4]))

    return take(lo) * (1 - frac.view(shape)) + take(hi) * frac.view(shape)


def augment_flip(x: torch.Tensor, generator=None) -> torch.Tensor:
    flip = _per_clip(_rand(x.shape[0], generator, x) < 0.5)
    return torch.where(flip, x.flip(-1), x)


def augment_video(video: torch.Tensor, config: AugmentConfig | None = None,
                  generator: torch.Generator | None = None) -> torch.Tensor:
    """Augment [B,C,T,H,W] clips in [-1,1]; same shape out, differentiable w.r.t. ``video``."""
    config = config or AugmentConfig()
    x = video
    if config.flip:
        x = augment_flip(x, generator)
    if config.color:
        x = augment_color(x, generator)
    if config.translation > 0:
        x = augment_translation(x, config.translation, generator)
    if config.cutout > 0:
        x = augment_cutout(x, config.cutout, generator)
    if config.time_stretch:
        x = augment_time_stretch(x, generator)
    return x


def blur_video(x: torch.Tensor, sigma: float, radius: int | None = None, padding: str = "reflect") -> torch.Tensor:
    """Spatial Gaussian blur (σ in pixels; taps out to ``radius`` pixels, 3σ if None; padded by ``padding``:
    ``reflect``, or ``constant`` for zeros outside the frame) of [B,C,T,H,W], frame by frame; σ <= 0
    returns ``x``.

    Blurring both real and generated clips early in training (StyleGAN3's fading D-input blur) makes D
    judge the coarse layout first, lanes and boxes, before the exact colours and hard edges of the
    raster, which a young generator cannot match yet.
    """
    if sigma <= 0:
        return x
    radius = max(1, int(3 * sigma + 0.5)) if radius is None else radius
    if padding == "reflect":  # reflection needs a frame wider than the kernel's reach
        radius = max(1, min(radius, min(x.shape[-2:]) - 1))
    taps = torch.arange(-radius, radius + 1, device=x.device, dtype=torch.float32)
    kernel = torch.exp(-0.5 * (taps / sigma) ** 2)
    kernel = (kernel / kernel.sum()).to(x.dtype)
    b, c, t, h, w = x.shape
    y = x.transpose(1, 2).reshape(b * t * c, 1, h, w)
    y = torch.nn.functional.pad(y, (radius, radius, radius, radius), mode=padding)
    y = torch.nn.functional.conv2d(y, kernel.view(1, 1, -1, 1))
    y = torch.nn.functional.conv2d(y, kernel.view(1, 1, 1, -1))
    return y.view(b, t, c, h, w).transpose(1, 2)

