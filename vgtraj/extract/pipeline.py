"""One clip in, two tables out: detect every frame, track, add relative dynamics and the ego's speed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vgtraj.extract.detect import CATEGORIES, EGO, LIGHT, DetectConfig, detect_clip
from vgtraj.extract.dynamics import DynamicsConfig, ego_motion_from_lights, relative_dynamics
from vgtraj.extract.track import TrackConfig, complete_occluded, track
from vgtraj.shards.clip import Clip


@dataclass
class ExtractConfig:
    detect: DetectConfig = field(default_factory=DetectConfig)
    track: TrackConfig = field(default_factory=TrackConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)


@dataclass
class ExtractResult:
    key: str
    num_frames: int
    tracks: dict[str, np.ndarray]  # columns of vgtraj.extract.tables.TRACK_COLUMNS
    lights: dict[str, np.ndarray]  # columns of vgtraj.extract.tables.LIGHT_COLUMNS
    noise_blobs: int = 0

    def counts(self) -> dict:
        cats = self.tracks["category"]
        out = {"frames": self.num_frames, "detections": int(len(cats)), "noise_blobs": self.noise_blobs}
        out.update({name: int(np.count_nonzero(cats == name)) for name in CATEGORIES})
        return out


def cut_aware_dynamics(det: dict, ids: np.ndarray, dt: float, config: DynamicsConfig) -> dict:
    """Relative dynamics where boxes cut by the border do not slide.

    The centre of a cut box's visible part slides as the box enters or leaves; its far edge (the
    detector's ``anchor_x/anchor_y``) moves with the box. Where the track is also seen uncut, its
    extent along the cut axis is known (median over those rows), so each row cut on one side of an
    axis gets its whole box's centre back (anchor + half the extent) and the track is differentiated as
    one series. A track never seen uncut is differentiated per run of rows cut the same way, at the
    anchor (runs of >= 3 frames); what is left keeps the estimate from all rows.
    """
    cut_sides = det["cut_sides"]
    x, y = det["x"].astype(np.float64).copy(), det["y"].astype(np.float64).copy()
    reliable = cut_sides == 0  # cut light discs were re-centred by the detector: cut_sides 0
    c, s = np.abs(np.cos(det["heading"])), np.abs(np.sin(det["heading"]))
    ext_x, ext_y = det["length"] * c + det["width"] * s, det["length"] * s + det["width"] * c
    never_whole = np.zeros(len(ids), bool)
    for tid in np.unique(ids[~reliable]):
        rows = ids == tid
        whole = rows & reliable
        cut_rows = np.flatnonzero(rows & ~reliable)
        if not whole.any():
            never_whole[cut_rows] = True
            continue
        ex, ey = float(np.median(ext_x[whole])), float(np.median(ext_y[whole]))
        side = cut_sides[cut_rows]
        top, bottom, left, right = (side & 1) > 0, (side & 2) > 0, (side & 4) > 0, (side & 8) > 0
        ok = ~(top & bottom) & ~(left & right)  # cut on both sides of an axis: its centre is unknown
        x[cut_rows] = np.where(top & ~bottom, det["anchor_x"][cut_rows] + ex / 2,
                               np.where(bottom & ~top, det["anchor_x"][cut_rows] - ex / 2, x[cut_rows]))
        y[cut_rows] = np.where(left & ~right, det["anchor_y"][cut_rows] + ey / 2,  # column 0 is +y (left)
                               np.where(right & ~left, det["anchor_y"][cut_rows] - ey / 2, y[cut_rows]))
        reliable[cut_rows[ok]] = True
    dyn = relative_dynamics(det["frame"], ids, x, y, dt, config, reliable=reliable)
    cut = np.flatnonzero(never_whole)
    if not cut.size:
        return dyn
    segment = ids[cut].astype(np.int64) * 16 + cut_sides[cut]
    seg_dyn = relative_dynamics(det["frame"][cut], segment, det["anchor_x"][cut], det["anchor_y"][cut], dt,
                                config)
    _, inverse, counts = np.unique(segment, return_inverse=True, return_counts=True)
    long_enough = counts[inverse] >= 3
    for k in dyn:
        dyn[k][cut] = np.where(long_enough, seg_dyn[k], dyn[k][cut])
    return dyn


def extract_clip(clip: Clip, config: ExtractConfig | None = None) -> ExtractResult:
    """Detect, track and differentiate one clip; frames of the wrong shape raise InputError."""
    cfg = config or ExtractConfig()
    meta = clip.meta or {}
    det = detect_clip(clip.frames, meta, cfg.detect, where=f"clip {clip.key}")
    num_frames = det["num_frames"]
    ids = track(det, cfg.track)
    complete_occluded(det, ids)
    dt = 1.0 / float(meta.get("fps") or 10.0)
    dyn = cut_aware_dynamics(det, ids, dt, cfg.dynamics)
    ego = det["category"] == EGO
    for k in dyn:  # the ego is the origin: zero relative motion by definition
        dyn[k][ego] = 0.0
    n = len(ids)
    tracks = {
        "clip": np.full(n, clip.key, dtype=object), "frame": det["frame"], "t": det["frame"] * dt,
        "track_id": ids, "category": np.asarray(CATEGORIES, dtype=object)[det["category"]],
        "x": det["x"], "y": det["y"], "heading": det["heading"], "length": det["length"],
        "width": det["width"], "area": det["area"], "color_r": det["color"][:, 0],
        "color_g": det["color"][:, 1], "color_b": det["color"][:, 2],
        "rectangularity": det["rectangularity"], "circularity": det["circularity"],
        "touches_border": det["touches_border"], "occluded": det["occluded"], **dyn,
    }
    li = np.flatnonzero(det["category"] == LIGHT)
    v, w = ego_motion_from_lights(det["frame"][li], det["x"][li], det["y"][li], dyn["rel_vx"][li],
                                  dyn["rel_vy"][li], num_frames, cfg.dynamics)
    fl = det["frame"][li]
    lights = {
        "clip": np.full(li.size, clip.key, dtype=object), "frame": fl, "t": fl * dt, "track_id": ids[li],
        "x": det["x"][li], "y": det["y"][li], "state": det["light_state"][li],
        "ego_speed": np.abs(v[fl]), "ego_yaw_rate": w[fl],
    }
    return ExtractResult(clip.key, num_frames, tracks, lights, det["noise_blobs"])
