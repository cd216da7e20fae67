"""Frame-to-frame tracking: Hungarian assignment on a gated cost, persistent ids, short gaps bridged.

Cost of pairing track i with detection j (only below every gate):

    d_ij / gate  +  w_color * |rgb_i - rgb_j| / color_gate  +  w_aspect * |log(aspect_i / aspect_j)|
    +  (type penalty: agent <-> unknown allowed at ``w_type``; other category changes forbidden)

where d_ij is the distance in ego-frame metres between the detection and the track's constant-velocity
prediction. The gate opens wider for tracks without a velocity yet (an oncoming car moves ~3 m per
frame relative to the ego at 10 Hz) and with every missed frame. Lights are matched on position only:
their colour is their state, which may change. Tracks missed for more than ``max_gap`` frames end;
unmatched detections start new ids. The ego is always track 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from vgtraj.extract.detect import AGENT, EGO, LIGHT, UNKNOWN


@dataclass
class TrackConfig:
    gate_m: float = 2.0  # for tracks with a velocity estimate
    new_gate_m: float = 4.5  # for tracks seen once
    gap_gate_m: float = 1.0  # extra gate per missed frame
    color_gate: float = 90.0  # RGB distance (0..255 units); real renders repeat colours exactly
    w_color: float = 1.0
    w_aspect: float = 0.3
    w_type: float = 0.5
    max_gap: int = 3  # frames a track may be missed and still continue
    velocity_smoothing: float = 0.6  # weight of the newest displacement in the velocity estimate


_BIG = 1e6


def _pair_tables(cfg: TrackConfig) -> tuple[np.ndarray, np.ndarray]:
    """[track category, detection category] -> (type penalty, inf = forbidden; colour weight)."""
    penalty = np.full((4, 4), np.inf)
    for c in (AGENT, LIGHT, UNKNOWN):
        penalty[c, c] = 0.0
    penalty[AGENT, UNKNOWN] = penalty[UNKNOWN, AGENT] = cfg.w_type
    color_w = np.ones((4, 4))
    color_w[LIGHT, LIGHT] = 0.0  # a light's colour is its state, which changes
    return penalty, color_w


def track(det: dict, config: TrackConfig | None = None) -> np.ndarray:
    """Track ids (int32, one per detection row of ``detect_clip``'s columns); rows must be frame-sorted."""
    cfg = config or TrackConfig()
    frame, cat = det["frame"], det["category"].astype(np.int64)
    n = len(frame)
    ids = np.full(n, -1, np.int32)
    ids[cat == EGO] = 0
    # per detection: [x, y, r, g, b, log aspect]; colours scaled so that the colour gate is 1
    feat = np.column_stack([det["x"], det["y"], det["color"] / cfg.color_gate,
                            np.log(np.maximum(det["length"], 1e-3) / np.maximum(det["width"], 1e-3))]).astype(np.float64)
    penalty, color_w = _pair_tables(cfg)
    # track state, preallocated (at most one track per detection): last features, velocity, category...
    t_feat, t_vel = np.zeros((n, 6)), np.zeros((n, 2))
    t_cat, t_last, t_hits = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.int64)
    active = np.zeros(0, np.int64)  # track indices (track id = index + 1)
    count = 0
    rows_all = np.flatnonzero(cat != EGO)
    if not rows_all.size:
        return ids
    f_rows = frame[rows_all]
    bounds = np.r_[0, np.flatnonzero(np.diff(f_rows)) + 1, rows_all.size]
    alpha = cfg.velocity_smoothing
    for a, b in zip(bounds[:-1], bounds[1:]):
        rows = rows_all[a:b]
        f = int(f_rows[a])
        active = active[f - t_last[active] <= cfg.max_gap + 1]
        unmatched = np.ones(rows.size, bool)
        if active.size:
            gap = f - t_last[active]
            tf = t_feat[active].copy()
            tf[:, :2] += t_vel[active] * gap[:, None]  # constant-velocity prediction
            diff = tf[:, None, :] - feat[rows][None]
            sq = diff * diff
            d = np.sqrt(sq[..., 0] + sq[..., 1])
            tc, dc = t_cat[active][:, None], cat[rows][None, :]
            cd = np.sqrt(sq[..., 2:5].sum(-1)) * color_w[tc, dc]
            gate = (np.where(t_hits[active] >= 2, cfg.gate_m, cfg.new_gate_m) + cfg.gap_gate_m * (gap - 1))[:, None]
            cost = d / gate + cfg.w_color * cd + cfg.w_aspect * np.abs(diff[..., 5]) + penalty[tc, dc]
            ok = (d <= gate) & (cd <= 1.0) & np.isfinite(cost)
            if ok.any():
                ti, dj = linear_sum_assignment(np.where(ok, cost, _BIG))
                good = ok[ti, dj]
                ti, dj = ti[good], dj[good]
                k, r = active[ti], rows[dj]
                step = (feat[r, :2] - t_feat[k, :2]) / gap[ti][:, None]
                t_vel[k] = np.where((t_hits[k] < 2)[:, None], step, alpha * step + (1 - alpha) * t_vel[k])
                t_feat[k] = feat[r]
                t_last[k] = f
                t_hits[k] += 1
                t_cat[k] = np.where(cat[r] != UNKNOWN, cat[r], t_cat[k])  # a track keeps its best category
                ids[r] = k + 1
                unmatched[dj] = False
        new = rows[unmatched]
        k = np.arange(count, count + new.size)
        t_feat[k], t_vel[k], t_cat[k], t_last[k], t_hits[k] = feat[new], 0.0, cat[new], f, 1
        ids[new] = k + 1
        count += new.size
        active = np.concatenate([active, k])
    return ids


def complete_occluded(det: dict, ids: np.ndarray, min_rows: int = 3, tolerance_m: float = 0.3) -> None:
    """Restore boxes whose end hides under a light disc, in place, from the track's own length.

    A disc covering one end of a vehicle (a car waiting at a red light) leaves a shorter blob whose
    centre is pulled away from the light. Where the same track was seen whole (not occluded, not cut
    by the border) in at least ``min_rows`` frames, an occluded detection shorter than that length
    is grown back towards the nearest light in its frame, and its centre moves by half the difference.
    """
    occ = det["occluded"] & (det["category"] != LIGHT)
    if not occ.any():
        return
    whole = ~det["occluded"] & ~det["touches_border"]
    lights = np.flatnonzero(det["category"] == LIGHT)
    for tid in np.unique(ids[occ]):
        rows = ids == tid
        ref = det["length"][rows & whole]
        if len(ref) < min_rows:
            continue
        length = float(np.median(ref))
        for r in np.flatnonzero(rows & occ):
            short = length - det["length"][r]
            cand = lights[det["frame"][lights] == det["frame"][r]]
            if short <= tolerance_m or not cand.size:
                continue
            c, s = np.cos(det["heading"][r]), np.sin(det["heading"][r])
            near = cand[np.argmin(np.hypot(det["x"][cand] - det["x"][r], det["y"][cand] - det["y"][r]))]
            side = np.sign((det["x"][near] - det["x"][r]) * c + (det["y"][near] - det["y"][r]) * s) or 1.0
            det["x"][r] += side * short / 2 * c
            det["y"][r] += side * short / 2 * s
            det["area"][r] *= length / det["length"][r]
            det["length"][r] = length
