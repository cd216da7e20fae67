"""Clip cutting and turn balancing.

A scene (at the raster's frame rate) is cut into windows of ``clip_frames`` every ``stride`` frames over
the span where the ego is valid. Scenes shorter than ``min_seconds`` are dropped; one shorter than a
clip is kept whole (``whole_scene``). A window is *turning* when the ego heading changes by more than
``turn_threshold_deg`` between its first and last frame (net change of the unwrapped heading, so
jitter while stopped does not count).

Turn balancing (``turn_balance``) moves the share of turning clips towards ``turn_fraction`` (the
paper's 40 % from WOMD's natural ~10 %):

* ``oversample`` (default): every window is kept and windows of the scarce kind are repeated. A repeat
  starts at a shifted offset of the same scene when one is free (every ``repeat_shift_seconds``, still
  of the same kind, not used by another window), otherwise it is a duplicate of its source window
  (marked ``duplicate`` in meta; it gets its own agent-colour seed). On a small or turn-poor dataset
  nothing is thrown away.
* ``undersample``: surplus windows of the abundant kind are dropped (a seeded sample), never repeated.
* ``off``: the natural mix.

:func:`balance` decides how many clips each window becomes; :func:`place_repeats` picks the repeats'
start frames within one scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vgtraj.raster.config import RasterConfig

MODES = ("oversample", "undersample", "off")


@dataclass(frozen=True)
class Window:
    start: int  # frame at the raster's fps
    num_frames: int
    turning: bool
    whole_scene: bool
    heading_change_deg: float


def cut_windows(ego_heading: np.ndarray, ego_valid: np.ndarray, config: RasterConfig) -> list[Window]:
    """Windows of one scene from the ego's unwrapped heading [T] (rad) and validity [T]."""
    span = _span(ego_valid, config)
    if span is None:
        return []
    first, last = span
    length = config.clip_frames
    if last - first + 1 < length:
        return [_window(ego_heading, first, last - first + 1, config, whole=True)]
    stride = max(1, int(round(config.stride_seconds * config.fps)))
    return [_window(ego_heading, s, length, config) for s in range(first, last - length + 2, stride)]


def shifted_windows(ego_heading: np.ndarray, ego_valid: np.ndarray, config: RasterConfig,
                    natural: list[Window]) -> list[Window]:
    """Other windows a repeat may use: starts every ``repeat_shift_seconds`` between the natural ones.

    Starts closer than one shift to a natural start are left out (they would be near-duplicates).
    Whole-scene windows have no room to shift.
    """
    span = _span(ego_valid, config)
    if span is None or not natural or natural[0].whole_scene:
        return []
    first, last = span
    length = config.clip_frames
    shift = max(1, int(round(config.repeat_shift_seconds * config.fps)))
    taken = np.array([w.start for w in natural])
    return [_window(ego_heading, s, length, config) for s in range(first, last - length + 2, shift)
            if np.abs(taken - s).min() >= shift]


def _span(ego_valid: np.ndarray, config: RasterConfig) -> tuple[int, int] | None:
    valid = np.flatnonzero(ego_valid)
    if not len(valid):
        return None
    first, last = int(valid[0]), int(valid[-1])
    span = last - first + 1
    if span / config.fps < config.min_seconds or span < 2:
        return None
    return first, last


def _window(heading: np.ndarray, start: int, length: int, config: RasterConfig, whole: bool = False) -> Window:
    change = float(np.degrees(abs(heading[start + length - 1] - heading[start])))
    return Window(start, length, change > config.turn_threshold_deg, whole, round(change, 3))


def balance(turning: np.ndarray, target: float | None, mode: str = "oversample", max_clips: int | None = None,
            seed: int = 0) -> np.ndarray:
    """How many clips each window becomes (int array): 0 dropped, 1 kept, k > 1 kept plus k - 1 repeats.

    ``target`` None or negative (or ``mode="off"``) keeps the natural mix. ``oversample`` keeps every
    window and repeats the kind that is short of the target (repeats spread evenly, the remainder to a
    seeded sample); a target of 0 or 1 cannot be reached by repeating and keeps the natural mix.
    ``undersample`` drops surplus windows of the abundant kind. ``max_clips`` caps the total and keeps
    the share (oversampling under a cap may drop straight windows while turning ones are repeated). When
    one kind runs out the other fills up and the achieved share moves away from the target (callers
    report it).
    """
    if mode not in MODES:
        raise ValueError(f"turn_balance must be one of {MODES}, got {mode!r}")
    turning = np.asarray(turning, bool)
    n = len(turning)
    rng = np.random.default_rng(seed)
    copies = np.zeros(n, np.int64)
    turn_idx, straight_idx = np.flatnonzero(turning), np.flatnonzero(~turning)
    n_t, n_s = len(turn_idx), len(straight_idx)
    if target is None or target < 0 or mode == "off" or n == 0:
        copies[rng.permutation(n)[: max_clips if max_clips is not None else n]] = 1
        return copies
    target = min(1.0, float(target))
    if mode == "oversample":
        k_t, k_s = n_t, n_s  # clips of each kind, repeats included
        if 0 < target < 1 and n_t and n_s:
            if n_t < target * n:
                k_t = max(n_t, _closest(target, n_s))
            else:
                k_s = max(n_s, _closest(1 - target, n_t))
        if max_clips is not None and k_t + k_s > max_clips:  # shrink both kinds, keeping the share
            k_t = int(round(max_clips * k_t / (k_t + k_s)))
            k_s = max_clips - k_t
    elif max_clips is None:  # undersample: as many clips as the scarcer kind allows at the target share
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
    for idx, k in ((turn_idx, k_t), (straight_idx, k_s)):
        copies[idx] = _spread(len(idx), k, rng)
    return copies


def _closest(share: float, others: int) -> int:
    """The count k whose share k / (k + others) is nearest ``share`` (0 < share < 1)."""
    exact = share * others / (1 - share)
    return min((int(np.floor(exact)), int(np.ceil(exact))), key=lambda k: (abs(k / (k + others) - share), k))


def _spread(n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """``k`` clips over ``n`` windows: ``k // n`` each, one more for a seeded sample of ``k % n``;
    ``k < n`` keeps a seeded sample of ``k`` windows once."""
    if n == 0:
        return np.zeros(0, np.int64)
    out = np.full(n, k // n, np.int64)
    out[rng.permutation(n)[: k % n]] += 1
    return out


def place_repeats(windows: list[Window], copies: list[int], shifted: list[Window]) -> list[list[tuple[Window, bool]]]:
    """Repeats of one scene's windows: for window i, ``copies[i] - 1`` (window, duplicate) pairs.

    Each shifted window belongs to the nearest window of its kind (turning or not) that is repeated; a
    repeat takes, from its source's share, the shifted window farthest from every start already used, so
    repeats spread over the scene; when its share is used up it duplicates its source window.
    """
    out: list[list[tuple[Window, bool]]] = [[] for _ in windows]
    used = [w.start for w, c in zip(windows, copies) if c > 0]
    pools: dict[int, list[Window]] = {}
    for cand in shifted:
        same = [i for i, w in enumerate(windows) if w.turning == cand.turning and copies[i] > 1]
        if same:
            nearest = min(same, key=lambda i: (abs(windows[i].start - cand.start), i))
            pools.setdefault(nearest, []).append(cand)
    for i, (w, c) in enumerate(zip(windows, copies)):
        pool = list(pools.get(i, []))
        for _ in range(max(0, c - 1)):
            if pool:
                best = max(pool, key=lambda s: (min(abs(s.start - u) for u in used), -s.start))
                pool.remove(best)
                used.append(best.start)
                out[i].append((best, False))
            else:
                out[i].append((w, True))
    return out
