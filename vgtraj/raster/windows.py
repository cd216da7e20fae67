"""Clip cutting and turn balancing.

A scene (at the raster's frame rate) is cut into windows of ``clip_frames`` every ``stride`` frames over
the span where the ego is valid. Scenes shorter than ``min_seconds`` are dropped; one shorter than a
clip is kept whole (``whole_scene``). A window is *turning* when the ego heading changes by more than
``turn_threshold_deg`` between its first and last frame (net change of the unwrapped heading, so
jitter while stopped does not count). :func:`balance` then picks windows so that turning ones make up
``turn_fraction`` of the result (the paper's 40 % from WOMD's natural ~10 %) by dropping surplus
straight (or turning) windows, never by duplicating clips.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vgtraj.raster.config import RasterConfig


@dataclass(frozen=True)
class Window:
    start: int  # frame at the raster's fps
    num_frames: int
    turning: bool
    whole_scene: bool
    heading_change_deg: float


def cut_windows(ego_heading: np.ndarray, ego_valid: np.ndarray, config: RasterConfig) -> list[Window]:
    """Windows of one scene from the ego's unwrapped heading [T] (rad) and validity [T]."""
    valid = np.flatnonzero(ego_valid)
    if not len(valid):
        return []
    first, last = int(valid[0]), int(valid[-1])
    span = last - first + 1
    length = config.clip_frames
    if span / config.fps < config.min_seconds or span < 2:
        return []
    if span < length:
        starts, length, whole = [first], span, True
    else:
        stride = max(1, int(round(config.stride_seconds * config.fps)))
        starts, whole = list(range(first, last - length + 2, stride)), False
    out = []
    for s in starts:
        change = float(np.degrees(abs(ego_heading[s + length - 1] - ego_heading[s])))
        out.append(Window(s, length, change > config.turn_threshold_deg, whole, round(change, 3)))
    return out


def balance(turning: np.ndarray, target: float | None, max_clips: int | None = None, seed: int = 0) -> np.ndarray:
    """Indices (sorted) of the windows to keep so that the turning share approaches ``target``.

    ``target`` None or negative keeps the natural mix. With ``max_clips`` the result has at most that
    many windows; when one kind runs short the other fills up and the achieved share moves away from
    the target (callers report it). The choice within each kind is a seeded random sample.
    """
    turning = np.asarray(turning, bool)
    n = len(turning)
    rng = np.random.default_rng(seed)
    turn_idx, straight_idx = np.flatnonzero(turning), np.flatnonzero(~turning)
    if target is None or target < 0:
        keep = rng.permutation(n)[: max_clips if max_clips is not None else n]
        return np.sort(keep)
    target = min(1.0, float(target))
    n_t, n_s = len(turn_idx), len(straight_idx)
    if max_clips is None:
        # as many clips as the scarcer kind allows at the target share
        if target >= 1.0:
            k_t, k_s = n_t, 0
        elif target <= 0.0:
            k_t, k_s = 0, n_s
        elif n_t * (1 - target) >= n_s * target:  # straight windows are the scarce kind
            k_s = n_s
            k_t = min(n_t, int(round(n_s * target / (1 - target))))
        else:
            k_t = n_t
            k_s = min(n_s, int(round(n_t * (1 - target) / target)))
        if k_t + k_s == 0:  # e.g. no turning windows at all: keep the straight ones rather than nothing
            k_s = n_s
    else:
        m = min(max_clips, n)
        k_t = min(n_t, int(round(target * m)))
        k_s = min(n_s, m - k_t)
        k_t = min(n_t, m - k_s)  # straight ones ran short: fill with turning ones
    keep = np.concatenate([rng.permutation(turn_idx)[:k_t], rng.permutation(straight_idx)[:k_s]])
    return np.sort(keep.astype(int))
