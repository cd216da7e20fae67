"""Exact, vectorised scan conversion: which pixel centres lie inside each box or disc.

OpenCV's non-antialiased fills also paint every pixel an edge passes through (boxes come out ~1 px
too large and their size depends on the sub-pixel phase); here a pixel belongs to a shape exactly when
its centre (c + 0.5, r + 0.5) is inside. Everything is numpy over all shapes of a clip at once: shapes
-> (shape, row) spans -> flat pixel indices, written into the clip's label image in one go.
"""

from __future__ import annotations

import numpy as np


def quad_spans(col: np.ndarray, row: np.ndarray, height: int, width: int):
    """Parallelograms ([K,4] corners in order, e.g. boxes) -> (shape, row, first col, last col) spans.

    A point is inside when p - centre = a*e1 + b*e2 with |a|, |b| <= 1 (e1, e2 the half-edge vectors);
    on a pixel row each of the two conditions is an interval of x, so a span is two interval ends.
    """
    cx, cy = col.mean(1), row.mean(1)
    e1x, e1y = (col[:, 0] - col[:, 3]) / 2, (row[:, 0] - row[:, 3]) / 2  # corner 3 -> 0: the first side
    e2x, e2y = (col[:, 1] - col[:, 0]) / 2, (row[:, 1] - row[:, 0]) / 2  # corner 0 -> 1: the second side
    r0 = np.maximum(0, np.ceil(row.min(1) - 0.5)).astype(np.int64)
    r1 = np.minimum(height - 1, np.floor(row.max(1) - 0.5)).astype(np.int64)
    shape, rows = _expand_rows(r0, r1)
    dy = rows + 0.5 - cy[shape]
    det = np.abs(e1x * e2y - e1y * e2x)[shape]
    lo = np.full(len(shape), -np.inf)
    hi = np.full(len(shape), np.inf)
    for ex, ey in ((e2x[shape], e2y[shape]), (e1x[shape], e1y[shape])):
        # |dx*ey - dy*ex| <= det  ->  dx in [(dy*ex - det)/ey, (dy*ex + det)/ey] (ey == 0: all or nothing)
        flat = np.abs(ey) < 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = (dy * ex - det) / ey, (dy * ex + det) / ey
        lo = np.where(flat, np.where(np.abs(dy * ex) <= det, lo, np.inf), np.maximum(lo, np.minimum(a, b)))
        hi = np.where(flat, hi, np.minimum(hi, np.maximum(a, b)))
    return _clip_spans(shape, rows, cx[shape] + lo, cx[shape] + hi, width)


def disc_spans(cx: np.ndarray, cy: np.ndarray, radius: float, height: int, width: int):
    """Discs (centres in pixels, one radius) -> (shape, row, first col, last col) spans."""
    r0 = np.maximum(0, np.ceil(cy - radius - 0.5)).astype(np.int64)
    r1 = np.minimum(height - 1, np.floor(cy + radius - 0.5)).astype(np.int64)
    shape, rows = _expand_rows(r0, r1)
    half = np.sqrt(np.maximum(0.0, radius**2 - (rows + 0.5 - cy[shape]) ** 2))
    return _clip_spans(shape, rows, cx[shape] - half, cx[shape] + half, width)


def paint_spans(flat: np.ndarray, spans, width: int, base: np.ndarray, value: np.ndarray) -> None:
    """Write ``value[shape]`` into ``flat`` (a flattened label image) at every pixel of every span.

    ``base[shape]`` is the flat index of the shape's frame origin. Numpy writes repeated indices in
    order, so where spans overlap the later one (higher shape index) wins.
    """
    shape, rows, first, last = spans
    lengths = last - first + 1
    start = base[shape] + rows * width + first
    pixels = np.repeat(start - (np.cumsum(lengths) - lengths), lengths) + np.arange(int(lengths.sum()))
    flat[pixels] = np.repeat(value[shape], lengths)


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
