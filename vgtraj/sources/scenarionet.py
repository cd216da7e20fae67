"""ScenarioNet scenario pickles -> Scenario, through an unpickler that cannot run code.

A pickle names the callables that rebuild its objects; a hostile one names ``os.system``. The
unpickler below resolves only numpy's array/scalar reconstruction and builtin containers, so anything
else is refused when its name is read, before it could be called.
"""

from __future__ import annotations

import importlib
import os
import pickle
from pathlib import Path

import numpy as np

from vgtraj.errors import InputError
from vgtraj.scenario import AgentType, Scenario, ScenarioError
from vgtraj.sources.womd import NOT_OBSERVED, light_states, median_dt, raw_codes, sort_key
from vgtraj.sources.womd_schema import SIGNAL_STATES

INDEX_FILES = {"dataset_summary.pkl", "dataset_mapping.pkl"}  # database indices, not scenes

_NUMPY_GLOBALS = {  # (module suffix after numpy._core / numpy.core, name)
    ("multiarray", "_reconstruct"), ("multiarray", "scalar"), ("numeric", "_frombuffer"),
}
_BUILTINS = {"dict", "list", "tuple", "set", "frozenset", "int", "float", "complex", "str", "bytes",
             "bytearray", "bool"}
_OTHER = {("numpy", "ndarray"): np.ndarray, ("numpy", "dtype"): np.dtype}


def _numpy_core(submodule: str):
    try:
        return importlib.import_module(f"numpy._core.{submodule}")
    except ImportError:  # numpy < 2
        return importlib.import_module(f"numpy.core.{submodule}")


class RestrictedUnpickler(pickle.Unpickler):
    """Admits numpy arrays, dtypes and scalars plus builtin containers; refuses every other global."""

    def __init__(self, stream, path):
        super().__init__(stream)
        self.path = path

    def find_class(self, module, name):
        if (module, name) in _OTHER:
            return _OTHER[module, name]
        if module in ("builtins", "__builtin__") and name in _BUILTINS:
            return getattr(__import__("builtins"), name)
        if module == "collections" and name in ("OrderedDict", "defaultdict"):
            return getattr(__import__("collections"), name)
        if module == "_codecs" and name == "encode":  # how protocol-2 pickles carry bytes
            return __import__("codecs").encode
        for prefix in ("numpy._core.", "numpy.core."):
            if module.startswith(prefix) and (module[len(prefix):], name) in _NUMPY_GLOBALS:
                return getattr(_numpy_core(module[len(prefix):]), name)
        raise InputError(self.path, f"refused to unpickle global {module}.{name}: scenario pickles may hold only "
                         "builtins and numpy arrays, so this file is corrupt or hostile (nothing was run)")

    def persistent_load(self, pid):
        raise InputError(self.path, "refused a persistent id: not a ScenarioNet scenario pickle")


def safe_load_pickle(path: str | os.PathLike):
    """Load a pickle with :class:`RestrictedUnpickler`; any failure is an InputError naming the file."""
    try:
        with open(path, "rb") as stream:
            return RestrictedUnpickler(stream, os.fspath(path)).load()
    except InputError:
        raise
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror or exc}") from None
    except Exception as exc:  # truncated/garbled pickles raise many types
        raise InputError(path, f"not a readable pickle ({type(exc).__name__}: {exc})") from None


load_pickle = safe_load_pickle  # the name vgtraj.sources.sumo imports


AGENT_TYPE = {"VEHICLE": AgentType.VEHICLE, "PEDESTRIAN": AgentType.PEDESTRIAN, "CYCLIST": AgentType.CYCLIST}
SIGNAL_CODE = {name: code for code, name in SIGNAL_STATES.items()}


def _column(state: dict, key: str, t: int, sid, path, agent) -> np.ndarray:
    try:
        arr = np.asarray(state[key], np.float64)
    except KeyError:
        raise ScenarioError(path, f"track {agent} has no state '{key}'", scenario_id=sid, field=key) from None
    if key == "position":
        arr = arr.reshape(arr.shape[0], -1) if arr.ndim else arr
        if arr.ndim != 2 or arr.shape[1] < 2:
            raise ScenarioError(path, f"track {agent} position has shape {arr.shape}, expected [T, 2 or 3]",
                                scenario_id=sid, field=key)
        arr = arr[:, :2]
    else:
        arr = arr.reshape(-1)  # nuScenes stores sizes as [T, 1]
    if arr.shape[0] != t:
        raise ScenarioError(path, f"track {agent} '{key}' has {arr.shape[0]} frames, the scene has {t} "
                            "(length mismatch)", scenario_id=sid, field=key)
    return arr


def scenario_from_scenarionet_dict(d: dict, path="<memory>") -> Scenario:
    """Map a loaded ScenarioNet scenario dict onto the contract (validated)."""
    if not isinstance(d, dict) or "tracks" not in d or "metadata" not in d:
        keys = sorted(map(str, d))[:8] if isinstance(d, dict) else type(d).__name__
        raise InputError(path, f"not a ScenarioNet scenario (expected keys tracks, metadata; found {keys})")
    meta = d["metadata"]
    sid = str(meta.get("scenario_id") or meta.get("id") or d.get("id") or "")
    dataset = str(meta.get("dataset", "unknown"))
    if "ts" not in meta:
        raise ScenarioError(path, "metadata has no 'ts' timestamps", scenario_id=sid, field="metadata.ts")
    dt = median_dt(meta["ts"], path, None, sid)
    t = int(np.asarray(meta["ts"]).size)
    tracks = d["tracks"]
    ids = [str(k) for k in tracks]
    n = len(ids)
    cols = {k: np.zeros((n, t), np.float32) for k in ("x", "y", "heading", "length", "width")}
    valid = np.zeros((n, t), bool)
    types = np.zeros(n, np.int8)
    for i, (key, track) in enumerate(tracks.items()):
        state = track["state"]
        pos = _column(state, "position", t, sid, path, key)
        cols["x"][i], cols["y"][i] = pos[:, 0], pos[:, 1]
        for name in ("heading", "length", "width"):
            cols[name][i] = _column(state, name, t, sid, path, key)
        valid[i] = _column(state, "valid", t, sid, path, key) > 0
        types[i] = AGENT_TYPE.get(str(track.get("type", "")), AgentType.OTHER)
    sdc = str(meta.get("sdc_id"))
    ego = ids.index(sdc) if sdc in ids else None
    lanes, lane_types, lane_ids = [], [], []
    for key, feature in d.get("map_features", {}).items():
        kind = str(feature.get("type", ""))
        poly = feature.get("polyline")
        if not kind.startswith("LANE_") or poly is None or len(poly) == 0:
            continue
        lanes.append(np.asarray(poly, np.float32).reshape(len(poly), -1)[:, :2])
        lane_types.append(kind)
        lane_ids.append(str(key))
    lights = {}
    for key, dyn in d.get("dynamic_map_states", {}).items():
        if str(dyn.get("type", "TRAFFIC_LIGHT")) != "TRAFFIC_LIGHT":
            continue
        light_id = str(dyn.get("lane", key))
        states = list(dyn.get("state", {}).get("object_state", []))[:t]
        raw = np.full(t, NOT_OBSERVED, np.int16)
        raw[: len(states)] = [NOT_OBSERVED if s is None else SIGNAL_CODE.get(str(s), 0) for s in states]
        stop = np.asarray(dyn.get("stop_point", (np.nan, np.nan)), np.float64).reshape(-1)[:2]
        lights[light_id] = (stop, raw)
    light_ids = sorted(lights, key=sort_key)
    lights_raw = np.stack([lights[k][1] for k in light_ids]) if light_ids else np.zeros((0, t), np.int16)
    scenario = Scenario(
        id=sid, source="sumo" if dataset == "sumo" else f"scenarionet:{dataset}",  # the contract's name for SUMO
        dt=dt, agent_ids=np.array(ids, dtype=str), agent_types=types,
        valid=valid, ego=ego, lanes=lanes, lane_types=lane_types,
        lights_pos=np.array([lights[k][0] for k in light_ids], np.float32).reshape(-1, 2),
        lights_state=light_states(lights_raw), lights_raw=lights_raw,
        meta={"file": os.fspath(path), "record": None, "dataset": dataset, "version": str(d.get("version", "")),
              "lane_ids": lane_ids, "light_ids": light_ids,
              "current_time_index": int(meta.get("current_time_index", 0) or 0)},
        **cols,
    )
    if ego is None:
        raise ScenarioError(path, f"metadata.sdc_id {sdc!r} is not a track id", scenario_id=sid, field="ego")
    _fix_nuscenes_ego(scenario)
    return scenario.validate(path)


def _fix_nuscenes_ego(s: Scenario) -> None:
    """ScenarioNet's nuScenes converter stores the ego car (4.08 x 1.73 m) with length and width swapped
    while its heading follows its motion; swap them back so the ego box points the way it drives."""
    ok = s.valid[s.ego]
    if s.meta["dataset"] != "nuscenes" or not ok.any():
        return
    if np.median(s.length[s.ego][ok]) < np.median(s.width[s.ego][ok]):
        s.length[s.ego], s.width[s.ego] = s.width[s.ego].copy(), s.length[s.ego].copy()
        s.meta["fixes"] = ["nuscenes ego length/width swapped back"]


def read_scenarionet(path: str | os.PathLike) -> Scenario:
    """One ScenarioNet scenario pickle -> validated Scenario (InputError/ScenarioError when bad)."""
    if Path(path).name in INDEX_FILES:
        raise InputError(path, "is a ScenarioNet database index, not a scene: pass the scene pickles or their folder")
    d = safe_load_pickle(path)
    try:
        return scenario_from_scenarionet_dict(d, path)
    except InputError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(path, f"malformed ScenarioNet scenario ({type(exc).__name__}: {exc})") from None



def scenario_to_scenarionet_dict(s: Scenario) -> dict:
    """The ScenarioNet dict for a Scenario (what the reader reads back), e.g. to convert WOMD scenes.

    Holds only what the contract holds: z, velocity and height are zero; map features are lanes only.
    """
    t = s.num_frames
    ts = np.arange(t) * s.dt
    kinds = {int(v): k for k, v in AGENT_TYPE.items()}
    tracks = {}
    for i, agent in enumerate(s.agent_ids.tolist()):
        position = np.zeros((t, 3), np.float32)
        position[:, 0], position[:, 1] = s.x[i], s.y[i]
        tracks[agent] = {"type": kinds.get(int(s.agent_types[i]), "OTHER"), "state": {
            "position": position, "heading": s.heading[i].copy(), "length": s.length[i].copy(),
            "width": s.width[i].copy(), "height": np.zeros(t, np.float32), "velocity": np.zeros((t, 2), np.float32),
            "valid": s.valid[i].copy()}, "metadata": {"object_id": agent}}
    lane_ids = s.meta.get("lane_ids") or [str(j + 1) for j in range(len(s.lanes))]
    map_features = {str(k): {"type": kind, "polyline": poly.copy()} for k, poly, kind in zip(lane_ids, s.lanes, s.lane_types)}
    light_ids = s.meta.get("light_ids") or [str(k + 1) for k in range(s.num_lights)]
    raw = raw_codes(s)
    dynamic = {}
    for k, light in enumerate(light_ids):
        names = [None if code == NOT_OBSERVED else SIGNAL_STATES.get(int(code), "LANE_STATE_UNKNOWN") for code in raw[k]]
        dynamic[str(light)] = {"type": "TRAFFIC_LIGHT", "lane": str(light), "stop_point": np.append(s.lights_pos[k], 0),
                               "state": {"object_state": names}}
    dataset = s.source.split(":", 1)[1] if s.source.startswith("scenarionet:") else s.source
    return {"id": s.id, "version": "vgtraj", "length": t, "tracks": tracks, "dynamic_map_states": dynamic,
            "map_features": map_features,
            "metadata": {"ts": ts, "sdc_id": s.ego_id, "dataset": dataset, "scenario_id": s.id,
                         "current_time_index": int(s.meta.get("current_time_index", 0) or 0)}}
