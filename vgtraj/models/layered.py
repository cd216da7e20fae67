"""The layered head: G draws a frame as the renderer does, a grey ground under agents and signals.

Why. A real frame holds few colours: a grey ground (white background, grey lanes, the black ego),
agents as boxes of one flat colour each, drawn at random from an HSV band (the clip contract,
``vgtraj/raster/colors.py``), and signal discs in three palette colours. The detector keeps only
blobs of one flat colour. A plain RGB head has to settle every pixel's colour on its own, and in a
short run it paints the mean of the agents it has seen at a place: pale blobs whose hue drifts across
them, which the detector cuts into specks (docs/learning.md, sessions 24-27). An RGB head beside an
agent layer does the same: G keeps painting with the RGB, whose gradient is the easier path, and
leaves the layer shut (session 28). So here G's last 1×1 conv gives per pixel a grey level, three
layer logits (ground, agent, signal; softmax), three agent-band coordinates and three signal logits.
The agent colour is averaged over the agent layer's neighbourhood (a normalised Gaussian, per frame),
so the pixels of one blob share one colour, and mapped into the band, so every agent G paints is one
the detector could keep. Colour can enter a frame only through the two layers.

The logits and band coordinates are G's conv output times ``gain`` (G starts their weights divided by
it, so the first frames are the same): G's Adam moves a weight by about its learning rate per step,
and at the demo's 2e-4 the layers stayed shut for 250 iterations (the agent layer's largest share of
a pixel 0.10, session 28) while the grey ground drew agents as dark smudges; ``gain`` = 8 lets the
layers move eight times as fast as the grey.

Measured on the demo (session 28, docs/learning.md; `--model.generator.head layered` on the demo preset,
750 iterations, read as the final report reads it): where the agent layer opens (seeds 0 and 2), the
agents are one flat colour (patch colour spread 19 against 24-42 with the RGB head) with few unknown
blobs, but still small and soft-edged, and all of one blue; with seed 1 the layer never opened and G
drew the agents as dark grey smudges with the ground's grey, which the detector does not count (no
agents at all). So it is an option, not the demo's head.

``hard`` shows D and the detector each pixel's most likely layer and signal (crisp edges, as the
renderer draws them) and passes the gradient through the softmax (straight through). On the demo (seed
0) it drew crisp agent-coloured specks and thin lines, 0.68× the real agents per frame, since D sees
nothing of a layer until it wins a pixel. Everything is
per frame and per pixel neighbourhood, so chunked synthesis stays exact.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from vgtraj.raster.colors import HUE_RANGE_DEG, SAT_RANGE, VAL_RANGE
from vgtraj.raster.config import DEFAULT_PALETTE

CHANNELS = 10  # grey, 3 layer logits, 3 band coordinates, 3 signal logits
SIGNALS = ("red", "yellow", "green")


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


def _straight_through(p: torch.Tensor, dim: int) -> torch.Tensor:
    """One-hot of the argmax along ``dim`` in the forward pass, the gradient of ``p`` in the backward."""
    hard = F.one_hot(p.argmax(dim), p.shape[dim]).movedim(-1, dim).to(p.dtype)
    return p + (hard - p).detach()


class LayeredFrames(nn.Module):
    """[B, 10, T, H, W] from G's last conv -> [B, 3, T, H, W] frames in [-1, 1] (module docstring).

    ``sigma`` (pixels) is the reach of the agent colour's averaging: about half a car's width at the
    frame's scale, so one blob shares one colour and two agents a car apart keep their own.
    ``signal_colours``: the palette's red, yellow and green as [3, 3] RGB in [-1, 1] (default palette
    if None)."""

    def __init__(self, sigma: float = 1.5, hard: bool = False, signal_colours=None, gain: float = 8.0,
                 ground_bias: float = 4.0):
        super().__init__()
        self.ground_bias = float(ground_bias)
        self.gain = float(gain)
        if not sigma > 0:
            raise ValueError(f"layered head sigma must be > 0, got {sigma}")
        self.hard = hard
        if signal_colours is None:
            signal_colours = [[c / 127.5 - 1.0 for c in DEFAULT_PALETTE[k]] for k in SIGNALS]
        self.register_buffer("signal_colours", torch.tensor(signal_colours, dtype=torch.float32).view(3, 3),
                             persistent=False)
        self.radius = max(1, math.ceil(2.5 * sigma))
        taps = torch.arange(-self.radius, self.radius + 1, dtype=torch.float32)
        g = torch.exp(-0.5 * (taps / sigma) ** 2)
        self.register_buffer("taps", g / g.sum(), persistent=False)

    def _blur(self, x: torch.Tensor) -> torch.Tensor:
        """Separable Gaussian over H and W of [B, C, T, H, W], per frame, zero outside the frame."""
        b, c, t, h, w = x.shape
        g = self.taps.to(x.dtype)
        y = x.transpose(1, 2).reshape(b * t, c, h, w)
        y = F.conv2d(y, g.view(1, 1, -1, 1).expand(c, 1, -1, 1).contiguous(), padding=(self.radius, 0), groups=c)
        y = F.conv2d(y, g.view(1, 1, 1, -1).expand(c, 1, 1, -1).contiguous(), padding=(0, self.radius), groups=c)
        return y.reshape(b, t, c, h, w).transpose(1, 2)

    def layers(self, out: torch.Tensor) -> torch.Tensor:
        """Per-pixel probabilities of ground, agent and signal [B, 3, T, H, W] (soft), from G's raw conv
        output ``out``."""
        bias = torch.tensor([self.ground_bias, 0.0, 0.0], dtype=out.dtype, device=out.device).view(1, 3, 1, 1, 1)
        return torch.softmax(out[:, 1:4] * self.gain + bias, dim=1)

    def forward(self, out: torch.Tensor) -> torch.Tensor:
        grey = out[:, 0:1].expand(-1, 3, -1, -1, -1)
        layer = self.layers(out)
        agent = layer[:, 1:2]
        colour = self._blur(agent * band_to_rgb(out[:, 4:7] * self.gain)) / (self._blur(agent) + 1e-4)
        signal = torch.softmax(out[:, 7:10] * self.gain, dim=1)
        if self.hard:
            layer, signal = _straight_through(layer, 1), _straight_through(signal, 1)
        signal_rgb = torch.einsum("bktwh,kc->bctwh", signal, self.signal_colours.to(out.dtype))
        return layer[:, 0:1] * grey + layer[:, 1:2] * colour + layer[:, 2:3] * signal_rgb
