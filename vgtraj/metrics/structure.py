"""Structural read of a set of clips: does it show traffic at all (ego, agents, lanes), and is it varied?

The divergences of ``evaluate`` need tracks; these measures need none, so they give a learning signal
from the first iterations of a GAN run (blurry samples have no tracks, but a lane-grey share or an
ego blob can already be counted). Used by the ``SceneStatsEval`` callback and ``vgtraj bench learn``.

Measures (the palette is the clip meta's, else the paper's):

* ``agents_per_frame``: flat-coloured box-shaped blobs per frame, the project's own detector
  (``vgtraj.extract.detect``, category ``agent``), read without the renderer's ``agent_colors`` hint.
* ``agents_per_frame_se``, ``lane_share_se``: the standard error of those two over clips (the standard
  deviation of the per-clip figure over the square root of the clip count; None for one clip). Agents come
  and go by clip: at the demo's iteration 750 (session 22), 16 generated clips of 15 s read 0.32 agents per
  frame, 64 clips of the same checkpoint 0.29 ± 0.05, and five noise draws of 64 read 0.29-0.60 in their
  first 32 frames, each with a standard error of 0.07-0.11 (docs/learning.md).
* ``agent_area_m2``: the median area of those blobs (None without any). A count alone can be met by
  specks: at the demo's iteration 750 G's "agents" had a median of 1.4 m² (4 pixels) where the real
  clips' have 7.6 m², most of them cut by the frame's edge (docs/learning.md).
* ``agent_patch_m2``, ``agent_patch_color_std``: the median area and RGB standard deviation (0..255) of
  the connected patches of agent-coloured pixels, before the detector's opening and colour split
  (``detect.agent_colour_patches``). A real agent is one patch of one flat colour (spread 0). At the demo's
  iteration 750, G's patches had a real car's size but a median spread of 31, so the detector split them
  into specks: these two say whether a run's agents are missing, small, or car-sized but soft.
* ``ego_present``: share of frames with the ego: a dark blob at the image centre (detector category
  ``ego``) whose area lies in ``ego_area_m2`` and whose rectangularity is at least ``ego_min_rect``.
* ``lane_share``: share of pixels within ``lane_tol`` (per channel, 0..255) of the lane grey.
* ``background_share``: the same for the background colour. A sample whose whole canvas drifts to a
  pale grey can score a real-looking ``lane_share`` without one lane; its background share gives it away.
* ``pairwise_l1``: mean absolute difference (0..1) between the frames of different clips at the same
  time index; ``diversity`` is that figure over the ``reference`` set's (real clips: ~1; samples
  collapsed onto one clip: ~0). ``temporal_l1``: the same between consecutive frames of one clip
  (frozen clips: 0).
* ``variation_rank``: along how many independent directions the clips differ from one another: the
  participation ratio (sum of eigenvalues squared over the sum of their squares) of the Gram matrix of the
  mean-removed clips, at most ``rank_clips`` of them (evenly spaced; at most ``rank_clips - 1``, 0 for
  identical clips). ``diversity`` cannot see it: clips that all move the one layout about can differ by as
  much L1 as real ones. The demo's real clips read 7.3 over 16 clips of different scenes (16 random
  windows: 4.4-5.6); its samples, whose features keep one to four directions of sample variation on the
  coarse grids from iteration 25 on, 1.4-2.1 (docs/learning.md). Fewer clips read lower, so compare
  sets of the same size.
* ``temporal_change``: share of pixels whose colour changes from one frame to the next by more than
  ``lane_tol`` in some channel: the motion a detector can see. ``temporal_l1`` cannot tell motion from
  shimmer: a generator whose agents stood still but whose whole canvas wavered by a few grey levels
  read 0.88x the real clips' ``temporal_l1`` and 0.13x their ``temporal_change``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vgtraj.errors import InputError

KEYS = ("clips", "frames", "agents_per_frame", "agents_per_frame_se", "agent_area_m2", "agent_patch_m2",
        "agent_patch_color_std", "ego_present", "lane_share", "lane_share_se", "background_share", "lights_per_frame",
        "unknown_per_frame", "pairwise_l1", "temporal_l1", "temporal_change", "diversity", "variation_rank")


@dataclass
class StructureConfig:
    lane_tol: int = 20  # lane grey +- this per channel; the palette's white is 55 away, black 200
    ego_area_m2: tuple[float, float] = (3.0, 20.0)  # WOMD/nuScenes egos are ~4.6 x 1.9 m (~9 m^2)
    ego_min_rect: float = 0.6
    max_pair_clips: int = 32  # pairwise L1 on at most this many clips ...
    max_pair_frames: int = 16  # ... and this many time indices (evenly spaced), so cost stays bounded
    rank_clips: int = 16  # variation_rank over at most this many clips (it grows with their number)


def structural_stats(clips_uint8, meta: dict | None = None, *, reference: dict | None = None,
                     config: StructureConfig | None = None) -> dict:
    """Structural measures of clips ``[N,T,H,W,3]`` uint8 (``meta``: raster meta with ``palette``, ppm).

    ``reference``: the result of this function on the real clips; gives ``diversity`` (else None).
    Returns a dict with the keys of ``KEYS`` (floats; counts as ints).
    """
    from vgtraj.extract import detect
    from vgtraj.extract.detect import AGENT, EGO, LIGHT, UNKNOWN, DetectConfig, detect_clip, palette_of

    cfg = config or StructureConfig()
    clips = _check(clips_uint8)
    n, t, h, w, _ = clips.shape
    meta = dict(meta or {})
    meta.pop("agent_colors", None)  # real and generated clips are read alike
    meta.update(height=h, width=w)
    det_cfg = DetectConfig()
    pal = palette_of(meta, det_cfg)
    ppm = float(meta.get("ppm", det_cfg.default_ppm))
    px_area = 1.0 / (float(meta.get("ppm_along", ppm)) * float(meta.get("ppm_across", ppm)))
    counts = {AGENT: 0, LIGHT: 0, UNKNOWN: 0}
    agent_areas, patch_px, patch_std, agents_of_clip = [], [], [], []
    ego_frames = 0
    for i in range(n):
        det = detect_clip(clips[i], meta, det_cfg, where=f"clip {i}")
        cat = det["category"]
        clip_counts = {c: int(np.count_nonzero(cat == c)) for c in counts}
        for c in counts:
            counts[c] += clip_counts[c]
        agents_of_clip.append(clip_counts[AGENT] / t)
        agent_areas.append(det["area"][cat == AGENT])
        ego = (cat == EGO) & (det["area"] >= cfg.ego_area_m2[0]) & (det["area"] <= cfg.ego_area_m2[1]) & (
            det["rectangularity"] >= cfg.ego_min_rect) & (det["area"] >= 4 * px_area)
        ego_frames += np.unique(det["frame"][ego]).size
        px, spread = detect.agent_colour_patches(clips[i], meta, det_cfg, where=f"clip {i}")
        patch_px.append(px)
        patch_std.append(spread)
    frames = n * t
    patch_px, patch_std = np.concatenate(patch_px), np.concatenate(patch_std)
    lane = np.asarray(pal["lane"], np.int16)
    near = near_colour(clips, lane, cfg.lane_tol)
    background = near_colour(clips, np.asarray(pal["background"], np.int16), cfg.lane_tol)
    pair = _pairwise_l1(clips, cfg)
    temporal, changed = _temporal(clips, cfg.lane_tol)
    diversity = None
    if reference is not None and reference.get("pairwise_l1"):
        diversity = pair / reference["pairwise_l1"] if pair is not None else None
    return {
        "clips": n, "frames": frames,
        "agents_per_frame": counts[AGENT] / frames, "ego_present": ego_frames / frames,
        "agent_area_m2": float(np.median(np.concatenate(agent_areas))) if counts[AGENT] else None,
        "agent_patch_m2": float(np.median(patch_px)) * px_area if patch_px.size else None,
        "agent_patch_color_std": float(np.median(patch_std)) if patch_std.size else None,
        "agents_per_frame_se": _standard_error(agents_of_clip),
        "lane_share": float(near.mean()), "lane_share_se": _standard_error(near.mean(axis=(1, 2, 3))),
        "background_share": float(background.mean()), "lights_per_frame": counts[LIGHT] / frames,
        "unknown_per_frame": counts[UNKNOWN] / frames, "pairwise_l1": pair, "temporal_l1": temporal,
        "temporal_change": changed,
        "diversity": diversity, "variation_rank": _variation_rank(clips, cfg),
    }


def _standard_error(per_clip) -> float | None:
    per_clip = np.asarray(per_clip, np.float64)
    return float(per_clip.std(ddof=1) / np.sqrt(per_clip.size)) if per_clip.size > 1 else None


def near_colour(clips: np.ndarray, colour: np.ndarray, tol: int) -> np.ndarray:
    """[N,T,H,W] bool: every channel within ``tol`` of ``colour`` (channel by channel: no int16 copy)."""
    near = np.ones(clips.shape[:-1], bool)
    for k in range(3):
        near &= np.abs(clips[..., k].astype(np.int16) - int(colour[k])) <= tol
    return near


def _temporal(clips: np.ndarray, tol: int) -> tuple[float, float]:
    """(mean |frame t+1 - frame t| / 255, share of pixels whose change exceeds ``tol`` in some channel)."""
    if clips.shape[1] < 2:
        return 0.0, 0.0
    total, changed = 0.0, 0
    for clip in clips:  # one clip at a time: an int16 copy of the whole set would be 2x its size
        step = np.abs(np.diff(clip.astype(np.int16), axis=0))
        total += float(step.mean())
        changed += int(np.count_nonzero(step.max(axis=-1) > tol))
    steps = clips.shape[0] * (clips.shape[1] - 1) * clips.shape[2] * clips.shape[3]
    return total / len(clips) / 255.0, changed / steps


def _check(clips) -> np.ndarray:
    arr = clips if isinstance(clips, np.ndarray) else np.stack([np.asarray(c) for c in clips])
    if arr.ndim == 4:  # one clip
        arr = arr[None]
    if arr.ndim != 5 or arr.shape[-1] != 3 or 0 in arr.shape:
        raise InputError("<clips>", f"structural_stats needs uint8 clips [N,T,H,W,3], got shape {arr.shape}")
    if arr.dtype != np.uint8:
        raise InputError("<clips>", f"structural_stats needs uint8 clips, got dtype {arr.dtype}")
    return arr


def _picked(clips: np.ndarray, num_clips: int, num_frames: int) -> np.ndarray:
    """[n, features] int16: ``num_clips`` evenly spaced clips, each at ``num_frames`` evenly spaced frames."""
    n, t = clips.shape[:2]
    pick = np.unique(np.linspace(0, n - 1, min(n, num_clips)).round().astype(int))
    times = np.unique(np.linspace(0, t - 1, min(t, num_frames)).round().astype(int))
    return clips[pick][:, times].reshape(len(pick), -1).astype(np.int16)


def _variation_rank(clips: np.ndarray, cfg: StructureConfig) -> float | None:
    """Participation ratio of the clip-to-clip variation (None for one clip, 0 for identical clips)."""
    if clips.shape[0] < 2:
        return None
    sub = _picked(clips, cfg.rank_clips, cfg.max_pair_frames).astype(np.float64)
    sub -= sub.mean(axis=0)
    return participation_ratio(np.linalg.eigvalsh(sub @ sub.T))


def participation_ratio(eigenvalues) -> float:
    """(sum of the eigenvalues)^2 / sum of their squares: how many directions carry a covariance's
    variance (negative rounding noise clipped; 0 for no variance at all)."""
    eig = np.clip(np.asarray(eigenvalues, np.float64), 0.0, None)
    return float(eig.sum() ** 2 / np.square(eig).sum()) if eig.sum() > 0 else 0.0


def _pairwise_l1(clips: np.ndarray, cfg: StructureConfig) -> float | None:
    """Mean |a - b| / 255 over pairs of different clips, frame t against frame t (None for one clip)."""
    if clips.shape[0] < 2:
        return None
    sub = _picked(clips, cfg.max_pair_clips, cfg.max_pair_frames)
    total, pairs = 0.0, 0
    for i in range(len(sub) - 1):
        total += float(np.abs(sub[i + 1:] - sub[i]).mean(1).sum())
        pairs += len(sub) - 1 - i
    return total / pairs / 255.0
