"""Capacity check: can a preset's generator memorise a few clips at all?

Fit ``G(z_i) -> clip_i`` by mean squared error for a handful of fixed noise sequences, with no
discriminator, through the preset's own ``Generator`` and optimiser settings. The result is compared
with the trivial answer, one per-pixel mean image sequence for every clip: ``ratio = loss /
mean_image_loss``. A generator that cannot get well below that (``ratio`` > 0.5) in a few hundred
steps of clean L2 gradients will not learn traffic from a discriminator's far noisier ones in a few
thousand, so a preset is worth GAN time only when it passes.

Adam runs with momentum (β1 = 0.9) here, unlike the GAN recipe's β1 = 0, which is there to follow a
moving discriminator; against a fixed target, β1 = 0 only adds noise (the probe preset's G at 32×18×16:
ratio 1.37 after 150 steps with β1 = 0, 0.66 with β1 = 0.9, same lr).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from vgtraj.models.generator import uint8_to_videos

PASS_RATIO = 0.5


def fit_clips(G: torch.nn.Module, clips: np.ndarray, steps: int = 300, lr: float = 0.003,
              betas: tuple[float, float] = (0.9, 0.99), seed: int = 0, log_every: int = 0) -> dict:
    """Fit ``G`` (trained in place) to uint8 clips ``[N,T,H,W,3]``; losses are in the [-1, 1] pixel scale."""
    target = uint8_to_videos(clips)
    n, _, t = target.shape[:3]
    gen = torch.Generator().manual_seed(seed)
    z = G.make_noise(n, t, generator=gen)
    mean_image_loss = float((target - target.mean(0, keepdim=True)).square().mean())
    G.train().requires_grad_(True)
    opt = torch.optim.Adam(G.parameters(), lr=lr, betas=betas)
    curve = []
    started = time.perf_counter()
    loss = torch.tensor(float("nan"))
    for step in range(steps):
        loss = (G(z) - target).square().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if log_every and (step + 1) % log_every == 0:
            curve.append([step + 1, round(loss.item() / mean_image_loss, 4)])
    seconds = time.perf_counter() - started
    with torch.no_grad():  # the fitted state, not the last step's pre-update loss
        final = float((G(z) - target).square().mean())
    ratio = final / mean_image_loss if mean_image_loss > 0 else float("nan")
    return {"loss": round(final, 6), "mean_image_loss": round(mean_image_loss, 6), "ratio": round(ratio, 4),
            "steps": steps, "seconds": round(seconds, 2), "clips": n, "frames": t,
            "height": int(target.shape[3]), "width": int(target.shape[4]),
            "passes": bool(ratio <= PASS_RATIO), "pass_ratio": PASS_RATIO,
            **({"curve": curve} if curve else {})}
