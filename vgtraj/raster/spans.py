"""Exact, vectorised scan conversion: which pixel centres lie inside each box or disc.

OpenCV's non-antialiased fills also paint every pixel an edge passes through (boxes come out ~1 px
too large and their size depends on the sub-pixel phase); here a pixel belongs to a shape exactly when
its centre (c + 0.5, r + 0.5) is inside. Everything is numpy over all shapes of a clip at once: shapes
-> (shape, row) spans -> flat pixel indices, which the renderer writes into a label image in one go.
"""

from __future__ import annotations

import numpy as np


def quad_spans(col: np.ndarray, row: np.ndarray, height: int, width: int):
    """Convex quads ([K,4] corner columns / rows, in order) -> (shape, row, first col, last col) spans."""
    r0 = np.maximum(0, np.ceil(row.min(1) - 0.5)).astype(np.int64)
    r1 = np.minimum(height - 1, np.floor(row.max(1) - 0.5)).astype(np.int64)
    shape, rows = _expand_rows(r0, r1)
    y = rows + 0.5
    x1, y1 = col[shape], row[shape]
    x2, y2 = np.roll(col, -1, 1)[shape], np.roll(row, -1, 1)[shape]
    yy = y[:, None]
    crosses = ((y1 <= yy) & (yy < y2)) | ((y2 <= yy) & (yy < y1))
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x1 + (yy - y1) * (x2 - x1) / (y2 - y1)
    lo = np.where(crosses, xs, np.inf).min(1)
    hi = np.where(crosses, xs, -np.inf).max(1)
    return _clip_spans(shape, rows, lo, hi, width)


def disc_spans(cx: np.ndarray, cy: np.ndarray, radius: float, height: int, width: int):
    """Discs (centres in pixels, one radius) -> (shape, row, first col, last col) spans."""
    r0 = np.maximum(0, np.ceil(cy - radius - 0.5)).astype(np.int64)
    r1 = np.minimum(height - 1, np.floor(cy + radius - 0.5)).astype(np.int64)
    shape, rows = _expand_rows(r0, r1)
    half = np.sqrt(np.maximum(0.0, radius**2 - (rows + 0.5 - cy[shape]) ** 2))
    return _clip_spans(shape, rows, cx[shape] - half, cx[shape] + half, width)


def span_pixels(shape, rows, first, last, width: int, base: np.ndarray):
    """Spans -> (shape of each pixel, flat pixel index ``base[shape] + row*width + col``)."""
    lengths = last - first + 1
    total = int(lengths.sum())
    offsets = np.cumsum(lengths) - lengths
    owner = np.repeat(np.arange(len(lengths)), lengths)
    start = base[shape] + rows * width + first
    pixels = np.repeat(start, lengths) + (np.arange(total) - offsets[owner])
    return shape[owner], pixels


def _expand_rows(r0, r1):
    n = np.maximum(0, r1 - r0 + 1)
    shape = np.repeat(np.arange(len(n)), n)
    rows = r0[shape] + (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n))
    return shape, rows


def _clip_spans(shape, rows, lo, hi, width):
    """Columns whose centre lies in [lo, hi], clipped to the frame; empty spans dropped."""
    with np.errstate(invalid="ignore"):
        first = np.maximum(0, np.ceil(np.nan_to_num(lo, nan=np.inf, posinf=1e9) - 0.5)).astype(np.int64)
        last = np.minimum(width - 1, np.floor(np.nan_to_num(hi, nan=-np.inf, neginf=-1e9) - 0.5)).astype(np.int64)
    keep = first <= last
    return shape[keep], rows[keep], first[keep], last[keep]
