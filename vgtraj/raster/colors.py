"""Agent colours: one per drawn agent (in agent order, from the clip seed), never confusable with the palette.

Rule (what the detector may rely on). Every non-ego agent colour is drawn from the HSV subspace

    hue in [165 deg, 315 deg]  (cyan - blue - violet - magenta),
    saturation in [0.45, 1.0], value in [0.5, 0.95],

which keeps it at least ``MIN_HUE_DISTANCE`` = 45 deg of hue from the three signal hues (red 0,
yellow ~50, green 120), and at least ``MIN_RGB_DISTANCE`` = 80 (Euclidean, 0..255 units) from white
background, grey lanes, black ego and the signal colours of the default palette. Samples are also
rejected if they fall within ``MIN_RGB_DISTANCE`` of any colour of the palette actually in use, so a
custom palette cannot sneak into the band. Within one clip, colours of different agents are kept at
least ``AGENT_SEPARATION`` apart when the sampler can find such a colour (best of a few tries otherwise),
which helps trackers tell touching boxes apart.
"""

from __future__ import annotations

import colorsys

import numpy as np

from vgtraj.errors import VgtrajError

HUE_RANGE_DEG = (165.0, 315.0)
SAT_RANGE = (0.45, 1.0)
VAL_RANGE = (0.5, 0.95)
MIN_RGB_DISTANCE = 80.0
MIN_HUE_DISTANCE = 45.0
AGENT_SEPARATION = 40.0
SIGNAL_HUES_DEG = (0.0, 50.0, 120.0)
_TRIES = 64


def hsv_to_rgb(h_deg, s, v) -> np.ndarray:
    """Vectorised HSV (hue in degrees, s and v in 0..1) -> RGB 0..255 (int16, [...,3])."""
    h = (np.asarray(h_deg, np.float64) % 360.0) / 60.0
    s, v = np.asarray(s, np.float64), np.asarray(v, np.float64)
    c = v * s
    x = c * (1 - np.abs(h % 2 - 1))
    z = np.zeros_like(h)
    sector = np.minimum(h.astype(int), 5)
    table = np.stack([np.stack(t, -1) for t in ((c, x, z), (x, c, z), (z, c, x), (z, x, c), (x, z, c), (c, z, x))])
    rgb = np.take_along_axis(table, sector[None, ..., None], 0)[0] + (v - c)[..., None]
    return np.rint(rgb * 255.0).astype(np.int16)


def hue_deg(rgb) -> float:
    r, g, b = (np.asarray(rgb, float) / 255.0).tolist()
    return colorsys.rgb_to_hsv(r, g, b)[0] * 360.0


def hue_distance(a_deg: float, b_deg: float) -> float:
    d = abs(a_deg - b_deg) % 360.0
    return min(d, 360.0 - d)


def agent_colors(count: int, seed: int, palette: dict[str, list[int]]) -> np.ndarray:
    """``count`` colours (uint8 [count,3] RGB), deterministic in ``seed``, obeying the module rule."""
    rng = np.random.default_rng(seed)
    fixed = np.array(list(palette.values()), np.float64).reshape(-1, 3)
    shape = (count, _TRIES)
    cand = hsv_to_rgb(rng.uniform(*HUE_RANGE_DEG, shape), rng.uniform(*SAT_RANGE, shape),
                      rng.uniform(*VAL_RANGE, shape)).astype(np.float64)
    channels = [np.ascontiguousarray(cand[..., k]) for k in range(3)]  # small-axis reductions are slow
    ok = np.ones(shape, bool)
    for colour in fixed:
        ok &= _dist2(channels, colour) >= MIN_RGB_DISTANCE**2
    if count and not ok.any(1).all():  # the palette itself covers the whole band: a configuration error
        raise VgtrajError("raster palette leaves no room for agent colours; use the default palette")
    # min distance of every remaining candidate to the colours chosen so far (-1 marks a forbidden one)
    sep = np.where(ok, np.inf, -1.0)
    out = np.zeros((count, 3), np.float64)
    for i in range(count):
        good = np.flatnonzero(sep[i] >= AGENT_SEPARATION)
        out[i] = cand[i, good[0] if len(good) else int(sep[i].argmax())]
        d = np.sqrt(_dist2([c[i + 1:] for c in channels], out[i]))
        np.minimum(sep[i + 1:], np.where(ok[i + 1:], d, -1.0), out=sep[i + 1:])
    return out.astype(np.uint8)


def _dist2(channels: list[np.ndarray], colour) -> np.ndarray:
    return (channels[0] - colour[0]) ** 2 + (channels[1] - colour[1]) ** 2 + (channels[2] - colour[2]) ** 2
