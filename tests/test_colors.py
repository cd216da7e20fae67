"""Agent colours stay out of the forbidden bands (the rule in vgtraj/raster/colors.py)."""

import colorsys

import numpy as np

from vgtraj.raster.colors import (
    AGENT_SEPARATION,
    MIN_HUE_DISTANCE,
    MIN_RGB_DISTANCE,
    SIGNAL_HUES_DEG,
    agent_colors,
    hsv_to_rgb,
    hue_deg,
    hue_distance,
)
from vgtraj.raster.config import DEFAULT_PALETTE


def test_colours_never_in_forbidden_bands():
    fixed = np.array(list(DEFAULT_PALETTE.values()), float)
    for seed in range(20):
        colours = agent_colors(60, seed, DEFAULT_PALETTE).astype(float)
        assert np.linalg.norm(colours[:, None] - fixed[None], axis=2).min() >= MIN_RGB_DISTANCE
        for c in colours:
            h = hue_deg(c)
            assert min(hue_distance(h, s) for s in SIGNAL_HUES_DEG) >= MIN_HUE_DISTANCE - 0.5
            _, s, v = colorsys.rgb_to_hsv(*(c / 255))
            assert s >= 0.44 and v >= 0.49  # clear of white, grey and black


def test_colours_seeded_and_distinct_within_a_clip():
    a, b = agent_colors(12, 7, DEFAULT_PALETTE), agent_colors(12, 7, DEFAULT_PALETTE)
    assert (a == b).all() and not (a == agent_colors(12, 8, DEFAULT_PALETTE)).all()
    d = np.linalg.norm(a[:, None].astype(float) - a[None].astype(float), axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= AGENT_SEPARATION


def test_custom_palette_is_respected():
    palette = dict(DEFAULT_PALETTE, lane=[60, 60, 220])  # a blue "lane" inside the agent band
    colours = agent_colors(40, 0, palette).astype(float)
    assert np.linalg.norm(colours - [60, 60, 220], axis=1).min() >= MIN_RGB_DISTANCE


def test_hsv_conversion_matches_colorsys():
    rng = np.random.default_rng(0)
    h, s, v = rng.uniform(0, 360, 500), rng.uniform(0, 1, 500), rng.uniform(0, 1, 500)
    ref = np.array([np.rint(np.array(colorsys.hsv_to_rgb(a / 360, b, c)) * 255) for a, b, c in zip(h, s, v)])
    assert np.abs(hsv_to_rgb(h, s, v) - ref).max() == 0
