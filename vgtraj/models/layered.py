"""The layered head: G draws a frame as the renderer does, from the palette's ground colours, agents
in flat band colours and the palette's signals.

Why. A real frame holds few colours: the ground (white background, grey lanes, the black ego), agents
as boxes of one flat colour each, drawn at random from an HSV band (the clip contract,
``vgtraj/raster/colors.py``), and signal discs in three palette colours. The detector keeps only blobs
of one flat colour. A plain RGB head has to settle every pixel's colour on its own, and in a short run
it paints the mean of the agents it has seen at a place: pale blobs whose hue drifts across them, which
the detector cuts into specks (docs/learning.md, sessions 24-27). So G's last 1×1 conv gives, per pixel,
three ground logits (background, lane, ego), three layer logits (ground, agent, signal), three
agent-band coordinates and three signal logits, each set through a softmax onto its palette colours.
The agent colour is averaged over the agent layer's neighbourhood (a normalised Gaussian, per frame),
so the pixels of one blob share one colour, and mapped into the band, so every agent G paints is one
the detector could keep.

What did not work on the way (session 28, the demo at 750 iterations). An agent mask over G's ordinary
RGB: the mask never opened, the RGB painting the usual pale blobs. A free grey level as the ground:
with one seed in three the agent layer never opened, and G drew the agents as dark grey smudges.
Logits taken as G's raw output: the layers stayed shut for 250 iterations, since G's Adam moves a
weight by about its learning rate (2e-4) per step and a layer had to move its logit by the ground's
bias of 4. So every channel is G's conv output times ``gain`` (G divides their initial weights by it,
so the first frames are the same and the head learns ``gain`` times as fast).

Measured (the demo preset, 750 iterations, read as the final report reads it; docs/learning.md,
sessions 28 and 29): alone, with seed 1 the best demo run of session 28 (agents 1.17× the real count per
frame, detected agents 3.24 m² against the RGB head's 1.44-2.16, mean JSD 0.370), while with seed 0 the
ego vanished (present in 1 % of frames), the centre box stuck in a mix of agent and signal layers where
the softmax leaves L1 and D almost no gradient. With the category pull (``model.category_pull``: a
cross-entropy of ``log_categories`` against the paired real clip's ``categories``) the ego is in every
frame of seeds 0/1/2 and each seed reads a lower mean JSD than the RGB head (0.426 / 0.400 / 0.393
against 0.476 / 0.414 / 0.447): the demo's head since session 29.

Decoding the samples (``forward(out, decode=True)``; G's ``head_decode argmax``, session 30). Trained
soft, an agent is a blob whose layer probability falls off towards its edges: drawn soft, the detector
keeps only its flat middle (2.16-3.24 m² against the real 5.76) and cuts its fringe into unknown
blobs. Painting each sample pixel in its most likely ground, layer and signal, as the renderer gives
each pixel one layer, draws the same blobs as flat boxes near the real size (3.6-5.0 m²) with almost no
unknown blobs (0.00-0.04 per frame, real 0.003), while training stays soft: D, the L1 pull and the
category pull see the blend, and their gradients reach every logit. Decoding keeps only agents whose
layer wins somewhere, so faint ones vanish: with the pull at 3, seed 0 kept 0.43× the real agents per
frame; at 10, 0.79× (docs/learning.md, session 30).

``hard`` shows D and the detector each pixel's most likely ground, layer and signal (crisp edges, as
the renderer draws them) already in training and passes the gradient through the softmax (straight
through). On the demo it drew crisp agent-coloured specks and thin lines, 0.68× the real agents per
frame (session 28, with the grey ground), and with the category pull a speckled road whose spread of
specks games the distance JSDs (mean JSD 0.279, session 29). Switched on for the last 250 of 750
iterations (seed 0, pull 3) it shrank the agents to specks again (0.22× the real count, session 30).
Everything is per frame and per pixel neighbourhood, so chunked synthesis stays exact.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from vgtraj.models.augment import blur_video
from vgtraj.raster.colors import HUE_RANGE_DEG, SAT_RANGE, VAL_RANGE
from vgtraj.raster.config import DEFAULT_PALETTE

CHANNELS = 12  # 3 ground logits, 3 layer logits, 3 band coordinates, 3 signal logits
GROUNDS = ("background", "lane", "ego")
SIGNALS = ("red", "yellow", "green")
CATEGORIES = GROUNDS + ("agent",) + SIGNALS  # what a pixel of a rendered frame is: its log-probabilities' order
PALETTE_TOLERANCE = 0.02  # in [-1, 1] pixels (2.5 uint8 levels): a real pixel this near a palette colour is it
DECODES = ("soft", "argmax")  # how G's samples are painted (Generator's head_decode)
BACKGROUND_BIAS = 4.0  # softmax(4, 0, 0): the ground starts 0.96 background, as most of a real frame is


def band_to_rgb(coords: torch.Tensor) -> torch.Tensor:
    """[B, 3, ...] unbounded band coordinates -> RGB in [-1, 1] inside the agent band (differentiable).

    Each coordinate goes through a sigmoid onto its range of the band (hue in degrees, saturation and
    value in 0..1); HSV -> RGB is the piecewise-linear formula c = v - v·s·clamp(min(k, 4 - k), 0, 1)
    with k = (n + hue/60) mod 6 and n = 5, 3, 1 for red, green, blue."""
    u = torch.sigmoid(coords)
    hue = HUE_RANGE_DEG[0] + (HUE_RANGE_DEG[1] - HUE_RANGE_DEG[0]) * u[:, 0:1]
    sat = SAT_RANGE[0] + (SAT_RANGE[1] - SAT_RANGE[0]) * u[:, 1:2]
    val = VAL_RANGE[0] + (VAL_RANGE[1] - VAL_RANGE[0]) * u[:, 2:3]
    n = torch.tensor([5.0, 3.0, 1.0], dtype=coords.dtype, device=coords.device).view(1, 3, *[1] * (coords.ndim - 2))
    k = torch.remainder(n + hue / 60.0, 6.0)
    rgb = val - val * sat * torch.minimum(k, 4.0 - k).clamp(0.0, 1.0)
    return rgb * 2.0 - 1.0


def palette_colours(palette: dict | None = None) -> dict[str, list[float]]:
    """The head's six palette colours as RGB in [-1, 1], from a raster palette (the default's where it
    names none)."""
    palette = {**DEFAULT_PALETTE, **(palette or {})}
    return {k: [float(c) / 127.5 - 1.0 for c in palette[k]] for k in GROUNDS + SIGNALS}


def _straight_through(p: torch.Tensor, dim: int) -> torch.Tensor:
    """One-hot of the argmax along ``dim`` in the forward pass, the gradient of ``p`` in the backward."""
    hard = F.one_hot(p.argmax(dim), p.shape[dim]).movedim(-1, dim).to(p.dtype)
    return p + (hard - p).detach()


def _paint(p: torch.Tensor, colours: torch.Tensor) -> torch.Tensor:
    """[B, K, T, H, W] weights over K colours [K, 3] -> [B, 3, T, H, W]."""
    return torch.einsum("bkthw,kc->bcthw", p, colours.to(p.dtype))


class LayeredFrames(nn.Module):
    """[B, 12, T, H, W] from G's last conv -> [B, 3, T, H, W] frames in [-1, 1] (module docstring).

    ``sigma`` (pixels) is the reach of the agent colour's averaging: about half a car's width at the
    frame's scale, so one blob shares one colour and two agents a car apart keep their own.
    ``colours``: ``palette_colours`` of the run's raster palette (the default palette's if None).
    ``ground_bias``: the ground layer's logit bias against the agent and signal layers."""

    def __init__(self, sigma: float = 1.5, hard: bool = False, colours: dict | None = None, gain: float = 8.0,
                 ground_bias: float = 4.0):
        super().__init__()
        if not sigma > 0:
            raise ValueError(f"layered head sigma must be > 0, got {sigma}")
        self.hard, self.gain, self.ground_bias = hard, float(gain), float(ground_bias)
        colours = colours or palette_colours()
        for name, keys in (("ground_colours", GROUNDS), ("signal_colours", SIGNALS)):
            self.register_buffer(name, torch.tensor([colours[k] for k in keys], dtype=torch.float32),
                                 persistent=False)
        self.sigma, self.radius = float(sigma), max(1, math.ceil(2.5 * sigma))

    def _blur(self, x: torch.Tensor) -> torch.Tensor:
        """Gaussian over H and W, per frame, zero outside the frame (so the normalised average below
        weighs only what lies inside it)."""
        return blur_video(x, self.sigma, radius=self.radius, padding="constant")

    def _logits(self, out: torch.Tensor, first: int, bias: float) -> torch.Tensor:
        """Channels [first, first + 3) of G's raw output, gained, the first one biased."""
        b = torch.tensor([bias, 0.0, 0.0], dtype=out.dtype, device=out.device).view(1, 3, 1, 1, 1)
        return out[:, first: first + 3] * self.gain + b

    def _softmax(self, out: torch.Tensor, first: int, bias: float) -> torch.Tensor:
        return torch.softmax(self._logits(out, first, bias), dim=1)

    def layers(self, out: torch.Tensor) -> torch.Tensor:
        """Per-pixel probabilities of ground, agent and signal [B, 3, T, H, W] (soft), from G's raw conv
        output ``out``."""
        return self._softmax(out, 3, self.ground_bias)

    def log_categories(self, out: torch.Tensor) -> torch.Tensor:
        """[B, 7, T, H, W] log-probabilities of each pixel's category (``CATEGORIES``) as the soft head
        draws it: a ground colour is the ground layer's share times that colour's, a signal likewise."""
        ground = F.log_softmax(self._logits(out, 0, BACKGROUND_BIAS), dim=1)
        layer = F.log_softmax(self._logits(out, 3, self.ground_bias), dim=1)
        signal = F.log_softmax(self._logits(out, 9, 0.0), dim=1)
        return torch.cat([layer[:, 0:1] + ground, layer[:, 1:2], layer[:, 2:3] + signal], dim=1)

    def categories(self, pixels: torch.Tensor) -> torch.Tensor:
        """[B, T, H, W] category index (``CATEGORIES``) of each pixel of rendered frames [B, 3, T, H, W] in
        [-1, 1]: the palette colour it matches (every channel within ``PALETTE_TOLERANCE``), else agent (the
        renderer keeps every agent colour far from the palette, ``vgtraj/raster/colors.py``)."""
        palette = torch.cat([self.ground_colours, self.signal_colours]).to(pixels.dtype)
        gap = (pixels[:, None] - palette.view(1, 6, 3, *[1] * (pixels.ndim - 2))).abs().amax(dim=2)
        nearest, index = gap.min(dim=1)
        index = torch.where(index < len(GROUNDS), index, index + 1)  # the agent sits between ground and signals
        return torch.where(nearest <= PALETTE_TOLERANCE, index, torch.full_like(index, len(GROUNDS)))

    def forward(self, out: torch.Tensor, decode: bool = False) -> torch.Tensor:
        """Frames from G's raw output; ``decode`` paints each pixel in its most likely ground, layer and
        signal (as ``hard`` does) for this call only: G's samples, not its training forward."""
        ground = self._softmax(out, 0, BACKGROUND_BIAS)
        layer = self.layers(out)
        agent = layer[:, 1:2]
        colour = self._blur(agent * band_to_rgb(out[:, 6:9] * self.gain)) / (self._blur(agent) + 1e-4)
        signal = self._softmax(out, 9, 0.0)
        if self.hard or decode:
            layer, signal, ground = (_straight_through(p, 1) for p in (layer, signal, ground))
        return (layer[:, 0:1] * _paint(ground, self.ground_colours) + layer[:, 1:2] * colour
                + layer[:, 2:3] * _paint(signal, self.signal_colours))
