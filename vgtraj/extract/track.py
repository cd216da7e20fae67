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


def track(det: dict, config: TrackConfig | None = None) -> np.ndarray:
    """Track ids (int32, one per detection row of ``detect_clip``'s columns); rows must be frame-sorted."""
    cfg = config or TrackConfig()
    frame, cat = det["frame"], det["category"]
    n = len(frame)
    ids = np.full(n, -1, np.int32)
    ids[cat == EGO] = 0
    pos = np.stack([det["x"], det["y"]], 1).astype(np.float64)
    color = det["color"].astype(np.float64)
    aspect = np.log(np.maximum(det["length"], 1e-3) / np.maximum(det["width"], 1e-3)).astype(np.float64)
    # track state, preallocated (at most one track per detection)
    t_pos, t_vel = np.zeros((n, 2)), np.zeros((n, 2))
    t_col, t_asp = np.zeros((n, 3)), np.zeros(n)
    t_cat, t_last, t_hits = np.zeros(n, np.int8), np.zeros(n, np.int64), np.zeros(n, np.int64)
    active = np.zeros(0, np.int64)  # track indices (track id = index + 1)
    count = 0
    bounds = [*np.searchsorted(frame, np.unique(frame)), n]
    alpha = cfg.velocity_smoothing
    for a, b in zip(bounds[:-1], bounds[1:]):
        rows = np.flatnonzero(cat[a:b] != EGO) + a
        f = int(frame[a])
        active = active[f - t_last[active] <= cfg.max_gap + 1]
        unmatched = np.ones(rows.size, bool)
        if active.size and rows.size:
            gap = f - t_last[active]
            pred = t_pos[active] + t_vel[active] * gap[:, None]
            d = np.linalg.norm(pred[:, None, :] - pos[rows][None], axis=2)
            gate = np.where(t_hits[active] >= 2, cfg.gate_m, cfg.new_gate_m) + cfg.gap_gate_m * (gap - 1)
            tc, dc = t_cat[active][:, None], cat[rows][None, :]
            cd = np.linalg.norm(t_col[active][:, None, :] - color[rows][None], axis=2)
            cd = np.where((tc == LIGHT) & (dc == LIGHT), 0.0, cd)
            soft = ((tc == AGENT) & (dc == UNKNOWN)) | ((tc == UNKNOWN) & (dc == AGENT))
            cost = (d / gate[:, None] + cfg.w_color * cd / cfg.color_gate
                    + cfg.w_aspect * np.abs(t_asp[active][:, None] - aspect[rows][None])
                    + np.where(soft, cfg.w_type, 0.0))
            ok = (d <= gate[:, None]) & (cd <= cfg.color_gate) & ((tc == dc) | soft)
            ti, dj = linear_sum_assignment(np.where(ok, cost, _BIG))
            good = ok[ti, dj]
            ti, dj = ti[good], dj[good]
            k, r = active[ti], rows[dj]
            step = (pos[r] - t_pos[k]) / np.maximum(f - t_last[k], 1)[:, None]
            first = (t_hits[k] < 2)[:, None]
            t_vel[k] = np.where(first, step, alpha * step + (1 - alpha) * t_vel[k])
            t_pos[k], t_col[k], t_asp[k], t_last[k] = pos[r], color[r], aspect[r], f
            t_hits[k] += 1
            t_cat[k] = np.where(cat[r] != UNKNOWN, cat[r], t_cat[k])  # a track keeps its best category
            ids[r] = k + 1
            unmatched[dj] = False
        new = rows[unmatched]
        k = np.arange(count, count + new.size)
        t_pos[k], t_vel[k], t_col[k], t_asp[k] = pos[new], 0.0, color[new], aspect[new]
        t_cat[k], t_last[k], t_hits[k] = cat[new], f, 1
        ids[new] = k + 1
        count += new.size
        active = np.concatenate([active, k])
    return ids
