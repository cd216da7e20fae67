"""Agent colours: one per agent, seeded, never confusable with the fixed palette.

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

HUE_RANGE_DEG = (165.0, 315.0)
SAT_RANGE = (0.45, 1.0)
VAL_RANGE = (0.5, 0.95)
MIN_RGB_DISTANCE = 80.0
MIN_HUE_DISTANCE = 45.0
AGENT_SEPARATION = 40.0
SIGNAL_HUES_DEG = (0.0, 50.0, 120.0)
_TRIES = 64


def hsv_to_rgb(h_deg: float, s: float, v: float) -> np.ndarray:
    r, g, b = colorsys.hsv_to_rgb((h_deg % 360.0) / 360.0, s, v)
    return np.rint(np.array([r, g, b]) * 255.0).astype(np.int16)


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
    out = np.zeros((count, 3), np.uint8)
    for i in range(count):
        best, best_sep = None, -1.0
        for _ in range(_TRIES):
            rgb = hsv_to_rgb(rng.uniform(*HUE_RANGE_DEG), rng.uniform(*SAT_RANGE), rng.uniform(*VAL_RANGE))
            if np.linalg.norm(fixed - rgb, axis=1).min() < MIN_RGB_DISTANCE:
                continue
            sep = np.linalg.norm(out[:i].astype(np.float64) - rgb, axis=1).min() if i else np.inf
            if sep > best_sep:
                best, best_sep = rgb, sep
            if sep >= AGENT_SEPARATION:
                break
        if best is None:  # the palette itself covers the whole band: a configuration error
            from vgtraj.errors import VgtrajError

            raise VgtrajError("raster palette leaves no room for agent colours; use the default palette")
        out[i] = best
    return out
