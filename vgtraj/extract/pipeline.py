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


def extract_clip(clip: Clip, config: ExtractConfig | None = None) -> ExtractResult:
    """Detect, track and differentiate one clip; frames of the wrong shape raise InputError."""
    cfg = config or ExtractConfig()
    meta = clip.meta or {}
    det = detect_clip(clip.frames, meta, cfg.detect, where=f"clip {clip.key}")
    num_frames = det["num_frames"]
    ids = track(det, cfg.track)
    complete_occluded(det, ids)
    dt = 1.0 / float(meta.get("fps") or 10.0)
    # centres of boxes cut by the border slide; cut light discs were re-centred by the detector
    reliable = ~det["touches_border"] | (det["category"] == LIGHT)
    dyn = relative_dynamics(det["frame"], ids, det["x"], det["y"], dt, cfg.dynamics, reliable=reliable)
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
