"""Separability check: can a fresh discriminator tell a checkpoint's G_ema clips from real ones?

A classifier two-sample test with the run's own D architecture: a freshly initialised D is trained
for a few hundred steps on real clips against a *fixed* set of G_ema clips (no generator step, no
R1), then scored on held-out clips of both. ``accuracy`` near 0.5 means D's architecture cannot see
a difference; near 1 it can. Read next to the run's own D loss: when a fresh D separates the
samples in 100 steps while the GAN's D sat at chance (loss ~1.39), the generator keeps escaping D
during the game, so the fix lies in the game (rates, steps, regularisation), not in D's capacity.
"""

from __future__ import annotations

import time

import numpy as np
import torch
import torch.nn.functional as F

from vgtraj.errors import VgtrajError
from vgtraj.models.generator import uint8_to_videos


def fresh_d_accuracy(make_d, real: np.ndarray, fake: np.ndarray, steps: int = 150, batch: int = 16,
                     lr: float = 0.002, betas: tuple[float, float] = (0.5, 0.99), seed: int = 0) -> dict:
    """Train ``make_d()`` on the first half of uint8 clips ``real``/``fake`` [N,T,H,W,3]; score the rest.

    The loss is the GAN's non-saturating one (softplus), so ``loss_first``/``loss_last`` (means over
    the first and last tenth of the steps) read on the same scale as the run's ``loss/D``.
    """
    torch.manual_seed(seed)
    n = min(len(real), len(fake))
    if n < 4:
        raise ValueError(f"need at least 4 clips on each side, got {len(real)} real and {len(fake)} generated")
    half = n // 2
    real_v, fake_v = uint8_to_videos(real[:n]), uint8_to_videos(fake[:n])
    D = make_d().train()
    opt = torch.optim.Adam(D.parameters(), lr=lr, betas=betas)
    rng = np.random.default_rng(seed)
    losses = []
    started = time.perf_counter()
    for _ in range(steps):
        r = real_v[rng.integers(0, half, batch)]
        f = fake_v[rng.integers(0, half, batch)]
        loss = F.softplus(D(f)).mean() + F.softplus(-D(r)).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    seconds = time.perf_counter() - started
    D.eval()
    with torch.no_grad():
        right = sum(int((D(real_v[i:i + batch]) > 0).sum()) + int((D(fake_v[i:i + batch]) < 0).sum())
                    for i in range(half, n, batch))
    tenth = max(1, steps // 10)
    return {"accuracy": round(right / (2 * (n - half)), 4), "held_out": 2 * (n - half), "trained_on": 2 * half,
            "steps": steps, "loss_first": round(float(np.mean(losses[:tenth])), 4),
            "loss_last": round(float(np.mean(losses[-tenth:])), 4), "chance_loss": round(2 * float(np.log(2)), 4),
            "seconds": round(seconds, 2)}


def discriminator_factory(ckpt: dict, path) -> tuple:
    """(a maker of fresh D's of the checkpoint's architecture, D's clip frames, the run's own D weights);
    the architecture is checked against the stored D weights first
    (:func:`~vgtraj.training.generate.fitting_weights`)."""
    from vgtraj.training.generate import fitting_weights
    from vgtraj.training.module import build_discriminator

    hp = ckpt["hyper_parameters"]
    state = fitting_weights(path, ckpt, "D.", lambda: build_discriminator(hp), "discriminator")
    return (lambda: build_discriminator(hp)), int(hp.get("train_frames", 128)), state


def real_windows(clips: list, frames: int, count: int, seed: int = 0) -> np.ndarray:
    """``count`` random ``frames``-long windows, the first half from the first half of ``clips`` and the
    second from the rest, so no clip lends windows to both the training and the held-out half."""
    rng = np.random.default_rng(seed)
    clips = [c for c in clips if len(c) >= frames]
    if len(clips) < 2:
        raise ValueError(f"need at least 2 real clips of >= {frames} frames, got {len(clips)}")
    order = rng.permutation(len(clips))
    halves = [order[: len(clips) // 2], order[len(clips) // 2:]]
    out = []
    for half, k in zip(halves, (count // 2, count - count // 2)):
        for i in rng.choice(half, k):
            start = int(rng.integers(0, len(clips[i]) - frames + 1))
            out.append(clips[i][start:start + frames])
    return np.stack(out)


def require_palette(raster: dict, where: str) -> None:
    """Agent negatives tell agents from the road by the data's palette: refuse data without one."""
    if not isinstance(raster.get("palette"), dict):
        raise VgtrajError(f"model.agent_negatives needs the data's palette (clips written by `vgtraj rasterize`) "
                          f"to tell agents from the road; {where} has none")


def erase_agents(windows: np.ndarray, palette: dict, tol: int = 30, specks: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Real windows [N,T,H,W,3] uint8 with their agents painted out (``specks`` > 0: shrunk to specks), and
    which windows had any; one window at a time (``erase_window``), so memory stays bounded at any size."""
    out = np.empty_like(windows)
    had = np.zeros(len(windows), bool)
    for n, window in enumerate(windows):
        erased, specked, had[n] = erase_window(window, palette, tol, specks)
        out[n] = specked if specks > 0 else erased
    return out, had


def erase_window(window: np.ndarray, palette: dict, tol: int = 30,
                 specks: int = 0) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """A real window [T,H,W,3] uint8 with its agents painted out, the same with every agent shrunk to a
    speck (None when ``specks`` is 0), and whether it had any agent.

    Real clips hold only palette colours (background, lanes, ego, signals) and the agents' own colours,
    which keep far from all of them (``vgtraj.raster.colors``). Every pixel further than ``tol`` from each
    palette colour is an agent's; it takes the colour of the nearest palette-coloured pixel of its frame
    (the road or background it covered). ``specks`` > 0 paints every agent back, in a copy, as a
    ``specks`` × ``specks`` square of its own mean colour at its centre: the specks a generator draws for
    agents before it draws cars (docs/learning.md), which no real agent looks like."""
    from scipy import ndimage

    from vgtraj.metrics.structure import near_colour

    agent = ~np.logical_or.reduce([near_colour(window, np.asarray(c, np.int16), tol) for c in palette.values()])
    erased = window.copy()
    specked = window.copy() if specks > 0 else None
    had = False
    for t in np.flatnonzero(agent.any(axis=(1, 2))):
        if agent[t].all():
            continue  # nothing to take a colour from
        _, (rows, cols) = ndimage.distance_transform_edt(agent[t], return_indices=True)
        erased[t] = window[t][rows, cols]
        had = True
        if specked is not None:
            specked[t] = erased[t]
            _paint_specks(specked[t], window[t], agent[t], specks)
    return erased, specked, had


def window_negatives(window: np.ndarray, palette: dict, specks: int = 0) -> dict:
    """One window's part of a batch's agent negatives, as tensors [3,T,H,W] uint8: ``erased``, ``specked``
    (with ``specks`` > 0) and ``has_agents``. Made per window (in the data workers, or by the module for a
    batch that does not carry them) and put together by :func:`gather_negatives` after collation."""
    erased, specked, had = erase_window(window, palette, specks=specks)
    out = {"erased": torch.from_numpy(erased).permute(3, 0, 1, 2), "has_agents": had}
    if specked is not None:
        out["specked"] = torch.from_numpy(specked).permute(3, 0, 1, 2)
    return out


def gather_negatives(batch: dict) -> dict:
    """A collated batch of :func:`window_negatives` parts → ``batch["negatives"]``: the erased copies of
    the windows that had agents, then their specked copies (parts removed from the batch)."""
    had = torch.as_tensor(batch.pop("has_agents"), dtype=torch.bool)
    parts = [batch.pop("erased")[had], *([batch.pop("specked")[had]] if "specked" in batch else [])]
    batch["negatives"] = torch.cat(parts)
    return batch


def _paint_specks(frame: np.ndarray, original: np.ndarray, agent: np.ndarray, size: int) -> None:
    """Each connected agent blob of ``original`` as a size×size square of its mean colour at its centre."""
    from scipy import ndimage

    labels, count = ndimage.label(agent)
    h, w = agent.shape
    for k, (r, c) in enumerate(ndimage.center_of_mass(agent, labels, range(1, count + 1)), 1):
        top = min(max(int(np.floor(r - size / 2 + 0.5)), 0), max(h - size, 0))
        left = min(max(int(np.floor(c - size / 2 + 0.5)), 0), max(w - size, 0))
        frame[top:top + size, left:left + size] = np.rint(original[labels == k].mean(axis=0)).astype(np.uint8)


@torch.no_grad()
def agent_sensitivity(D, real: np.ndarray, palette: dict, fake: np.ndarray | None = None, batch: int = 16) -> dict:
    """The run's own D on real windows with their agents and on the same windows with them painted out
    (``erase_agents``), over the windows that had agents. A D that rewards agents scores the originals
    higher: ``erased_lower_share`` near 1. Near 0.5 it ignores them, below it counts them against a clip,
    and then G is pushed to draw none (docs/learning.md). D is read in eval mode and left in the mode it
    came in."""
    erased, had = erase_agents(real, palette)
    keep = np.flatnonzero(had)
    if len(keep) < 2:
        raise ValueError(f"only {len(keep)} of {len(real)} real windows show an agent")
    device = next(D.parameters(), torch.zeros(())).device

    def scores(clips):
        return torch.cat([D(uint8_to_videos(clips[i:i + batch]).to(device)).float().flatten()
                          for i in range(0, len(clips), batch)]).cpu().numpy()

    was_training = D.training
    D.eval()
    try:
        with_agents, without = scores(real[keep]), scores(erased[keep])
        generated = scores(fake) if fake is not None else None
    finally:
        D.train(was_training)
    out = {"windows_with_agents": int(len(keep)), "d_real": round(float(with_agents.mean()), 4),
           "d_real_agents_erased": round(float(without.mean()), 4),
           "erased_lower_share": round(float(np.mean(without < with_agents)), 4)}
    if generated is not None:
        out["d_generated"] = round(float(generated.mean()), 4)
    return out
