"""Cutting recorded SUMO windows into scenes: ego choice and the ScenarioNet scene dict.

A :class:`Window` holds what libsumo recorded (box centres and math headings already converted from
SUMO's front bumper and compass angle); :func:`scene_dict` crops it around one ego into ScenarioNet's
layout, built from builtins and numpy arrays only so restricted unpicklers load it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from vgtraj.scenario import LightState

CYCLIST_CLASSES = {"bicycle", "motorcycle", "moped"}

# SUMO signal character -> (LightState, ScenarioNet state, ScenarioNet state on a turn-only lane)
SIGNAL_CODES = {
    "r": (LightState.RED, "LANE_STATE_STOP", "LANE_STATE_ARROW_STOP"),
    "u": (LightState.RED, "LANE_STATE_STOP", "LANE_STATE_ARROW_STOP"),  # red+amber: still stop
    "s": (LightState.RED, "LANE_STATE_FLASHING_STOP", "LANE_STATE_FLASHING_STOP"),  # stop, then go
    "y": (LightState.YELLOW, "LANE_STATE_CAUTION", "LANE_STATE_ARROW_CAUTION"),
    "o": (LightState.YELLOW, "LANE_STATE_FLASHING_CAUTION", "LANE_STATE_FLASHING_CAUTION"),
    "G": (LightState.GREEN, "LANE_STATE_GO", "LANE_STATE_ARROW_GO"),
    "g": (LightState.GREEN, "LANE_STATE_GO", "LANE_STATE_ARROW_GO"),
    "O": (LightState.UNKNOWN, "LANE_STATE_UNKNOWN", "LANE_STATE_UNKNOWN"),
}


@dataclass
class Window:
    """One recorded window: per-vehicle arrays [N, F] (box centres, math headings) and signal strings."""

    start: float  # simulation time of frame 0
    ids: list
    static: list  # per vehicle (vclass, length, width, height)
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    valid: np.ndarray
    signals: dict  # tls id -> list of F state strings
    cut: dict  # vehicle id -> why its track ends early ("teleport", "yaw_jump")


def pick_egos(win: Window, cfg, used: set, rng: np.random.Generator) -> list[int]:
    """Indices of up to ``egos_per_window`` unused egos, valid throughout, moving, with enough traffic."""
    mid = win.valid.shape[1] // 2
    full = win.valid.all(axis=1)
    travel = np.hypot(win.x[:, -1] - win.x[:, 0], win.y[:, -1] - win.y[:, 0])
    here = win.valid[:, mid]
    cands = []
    for i, vid in enumerate(win.ids):
        if not full[i] or vid in used or win.static[i][0] not in cfg.ego_classes or travel[i] < cfg.ego_min_travel:
            continue
        d = np.hypot(win.x[here, mid] - win.x[i, mid], win.y[here, mid] - win.y[i, mid])
        if int((d <= cfg.ego_radius).sum()) - 1 >= cfg.min_neighbors:
            cands.append(i)
    if not cands:
        return []
    take = min(cfg.egos_per_window, len(cands))
    return sorted(int(i) for i in rng.choice(cands, size=take, replace=False))


def scene_dict(win: Window, ego: int, smap, cfg, scene_id: str, info: dict) -> dict:
    """The ScenarioNet layout (builtins and numpy arrays only) for the scene around ``ego``."""
    frames = win.valid.shape[1]
    ex, ey = win.x[ego], win.y[ego]
    near = win.valid & (np.hypot(win.x - ex, win.y - ey) <= cfg.agent_radius)
    keep = [i for i in range(len(win.ids)) if near[i].any()]
    tracks = {}
    for i in keep:
        vid = win.ids[i]
        vclass, length, width, height = win.static[i]
        valid = win.valid[i]
        kind = "CYCLIST" if vclass in CYCLIST_CLASSES else "VEHICLE"
        h = win.heading[i]

        def col(values, valid=valid):
            return np.where(valid, values, 0.0).astype(np.float32)

        position = np.stack([col(win.x[i]), col(win.y[i]), np.zeros(frames, np.float32)], axis=1)
        velocity = np.stack([col(win.speed[i] * np.cos(h)), col(win.speed[i] * np.sin(h))], axis=1)
        tracks[vid] = {
            "type": kind,
            "state": {
                "position": position, "heading": col(h), "velocity": velocity,
                "length": col(np.full(frames, length)), "width": col(np.full(frames, width)),
                "height": col(np.full(frames, height)), "valid": valid.copy(),
            },
            "metadata": {"track_length": frames, "type": kind, "object_id": vid, "dataset": "sumo",
                         "sumo_vclass": vclass},
        }
    path = np.stack([ex, ey], axis=1)[:: max(1, int(round(1.0 / cfg.step_length)))]
    map_features = {}
    for lane_id, (kind, pts, width, speed) in smap.lanes.items():
        if _distance(path, pts) > cfg.map_radius:
            continue
        poly = np.concatenate([pts, np.zeros((len(pts), 1))], axis=1).astype(np.float32)
        map_features[lane_id] = {"type": kind, "polyline": poly, "width": float(width),
                                 "speed_limit_kmh": float(speed * 3.6)}
    lights = {}
    for light in smap.lights:
        sp = np.asarray(light.stop_point)
        if _distance(path, sp[None]) > cfg.map_radius:
            continue
        raw = [s[light.link_index] for s in win.signals[light.tls]]
        codes = [SIGNAL_CODES.get(c, SIGNAL_CODES["O"]) for c in raw]
        lights[light.id] = {
            "type": "TRAFFIC_LIGHT",
            "lane": light.lane,
            "stop_point": np.array([sp[0], sp[1], 0.0], np.float32),
            "state": {"object_state": [c[2] if light.arrow else c[1] for c in codes], "sumo_state": raw},
            "metadata": {"track_length": frames, "type": "TRAFFIC_LIGHT", "object_id": light.id,
                         "dataset": "sumo", "tls_id": light.tls, "link_index": light.link_index},
        }
    sdc = win.ids[ego]
    metadata = {
        "ts": (np.arange(frames) * cfg.step_length).astype(np.float32),
        "metadrive_processed": False, "coordinate": "sumo", "sdc_id": sdc, "dataset": "sumo",
        "scenario_id": scene_id, "source_file": info["source_file"], "track_length": frames,
        "current_time_index": 0, "sdc_track_index": list(tracks).index(sdc), "objects_of_interest": [],
        "tracks_to_predict": {}, "sim_time": float(win.start), **info["extra"],
        "ended_tracks": {win.ids[i]: win.cut[win.ids[i]] for i in keep if win.ids[i] in win.cut},
    }
    metadata["object_summary"] = {k: _object_summary(t, k) for k, t in tracks.items()}
    metadata["number_summary"] = _number_summary(metadata["object_summary"], lights, map_features)
    return {"id": scene_id, "version": info["version"], "length": frames, "tracks": tracks,
            "dynamic_map_states": lights, "map_features": map_features, "metadata": metadata}


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between two point sets (small sets: a dense matrix is fastest)."""
    return float(np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1).min()))


def _object_summary(track: dict, oid: str) -> dict:
    valid = track["state"]["valid"]
    pos = track["state"]["position"][valid, :2]
    runs = np.flatnonzero(np.diff(np.concatenate([[0], valid.astype(int), [0]])))
    return {"type": track["type"], "object_id": oid, "track_length": int(len(valid)),
            "moving_distance": float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum()),
            "valid_length": int(valid.sum()), "continuous_valid_length": int(runs[1] - runs[0]) if len(runs) else 0}


def _number_summary(objects: dict, lights: dict, map_features: dict) -> dict:
    types = sorted({o["type"] for o in objects.values()})
    moving = [o for o in objects.values() if o["moving_distance"] > 1.0]
    return {
        "object_types": types, "num_objects": len(objects), "num_moving_objects": len(moving),
        "num_objects_each_type": {t: sum(o["type"] == t for o in objects.values()) for t in types},
        "num_moving_objects_each_type": {t: sum(o["type"] == t for o in moving) for t in types},
        "num_traffic_lights": len(lights), "num_map_features": len(map_features),
        "dynamic_object_states_types": ["TRAFFIC_LIGHT"] if lights else [],
    }


def summary_entry(metadata: dict) -> dict:
    """ScenarioNet stores the summary with arrays as lists."""
    entry = copy.deepcopy(metadata)
    entry["ts"] = [float(t) for t in metadata["ts"]]
    return entry
