"""ScenarioNet scenario pickles -> Scenario, loaded by :mod:`vgtraj.sources.safe_pickle`.

A pickle can run code and can make numpy trust forged state; ``safe_pickle`` admits a short list of
names, each bound to a constructor of its own that validates before it builds, so a hostile file is
reported as an InputError (what is admitted and why it is safe: that module's docstring). The
mapping below then bounds what a scene may make us allocate by the size of its file.
"""

from __future__ import annotations

import itertools
import math
import operator
import os
from pathlib import Path

import numpy as np

from vgtraj.errors import InputError
from vgtraj.scenario import AgentType, Scenario, ScenarioError
from vgtraj.sources import safe_pickle
from vgtraj.sources.womd import NOT_OBSERVED, light_states, median_dt, raw_codes, sort_key
from vgtraj.sources.womd_schema import SIGNAL_STATES

INDEX_FILES = {"dataset_summary.pkl", "dataset_mapping.pkl"}  # database indices, not scenes


def safe_load_pickle(path: str | os.PathLike):
    """Load a pickle with the validating unpickler; any failure is an InputError naming the file."""
    return safe_pickle.load(path)


load_pickle = safe_load_pickle  # the name vgtraj.sources.sumo imports


AGENT_TYPE = {"VEHICLE": AgentType.VEHICLE, "PEDESTRIAN": AgentType.PEDESTRIAN, "CYCLIST": AgentType.CYCLIST}
SIGNAL_CODE = {name: code for code, name in SIGNAL_STATES.items()}


class _Budget:
    """How many array elements one scene may make us allocate, in proportion to its file's size.

    A pickle can reference one array (or list) a million times for two bytes each; converting every
    reference would multiply memory without bound. Real scenes use ~0.03 elements per file byte.
    """

    def __init__(self, path, limit: int | None):
        self.path, self.limit, self.left = path, limit, limit

    def charge(self, value, what: str, sid: str, count: int | None = None) -> None:
        if self.limit is None:
            return
        self.left -= _element_count(value, self.path, what, sid) if count is None else count
        if self.left < 0:
            raise ScenarioError(self.path, f"needs more than {self.limit} array elements (at {what}), more data than "
                                "the file holds: it references shared or hostile data", scenario_id=sid, field=what)


def _element_count(value, path, what: str, sid: str) -> int:
    """Elements ``np.asarray(value)`` would make, counted without making them (2 levels of lists at most)."""
    if isinstance(value, np.ndarray):
        return value.size
    if not isinstance(value, (list, tuple)):
        return 1
    count, flat = 0, set()  # ids of inner lists already checked: shared references are checked once
    for item in value:
        if isinstance(item, np.ndarray):
            count += item.size
        elif isinstance(item, (list, tuple)):
            if id(item) not in flat:
                if any(isinstance(x, (list, tuple, np.ndarray)) for x in item):
                    raise ScenarioError(path, f"{what} nests lists more than 2 deep", scenario_id=sid, field=what)
                flat.add(id(item))
            count += len(item)
        else:
            count += 1
    return count


def _text(value, path, what: str, sid: str = "") -> str:
    """An id or type name as text: strings and numbers only (str() of a crafted container can be huge)."""
    if isinstance(value, str):
        return str(value)
    if isinstance(value, (int, float, np.integer, np.floating)) or value is None:
        return str(value)
    raise ScenarioError(path, f"{what} is a {type(value).__name__}, not text", scenario_id=sid, field=what)


def _column(state: dict, key: str, t: int, sid, path, agent, budget: _Budget) -> np.ndarray:
    try:
        value = state[key]
    except KeyError:
        raise ScenarioError(path, f"track {agent} has no state '{key}'", scenario_id=sid, field=key) from None
    budget.charge(value, f"tracks.{agent}.state.{key}", sid)
    arr = np.asarray(value, np.float64)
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


# The mappings below come in pairs: one for the arrays real scenes hold (one numpy call per field for all
# tracks, one float32 copy for all lanes: ~40 % less CPU for the shared real scenes than field by field),
# and the field-by-field reference, which runs whenever anything is unusual (a list, another dtype or shape,
# a missing key, a non-text id or type, the budget spent) and names the first problem as it always has.
# The fast one never raises, gives what the reference gives (tests/test_scenarionet_fast_path.py), and
# charges the budget the same elements, only once it has checked they fit.

_STATE_KEYS = ("position", "heading", "length", "width", "valid")
_state_fields = operator.itemgetter(*_STATE_KEYS)
# float32 / float64 in either byte order: going through float64 first, as the reference does, changes no value
_FLOATS = frozenset(np.dtype(f"{order}f{size}") for order in "<>" for size in (4, 8))
_FLOATS_OR_BOOL = _FLOATS | {np.dtype(bool)}
_shape, _dtype, _size = (operator.attrgetter(name) for name in ("shape", "dtype", "size"))
_first, _second = operator.itemgetter(0), operator.itemgetter(1)
_type_or_blank = operator.methodcaller("get", "type", "")


def _field_elements(arrays: tuple, t: int, position: bool) -> int | None:
    """Elements of one state field over all tracks, or None unless every track holds the same usual array."""
    if set(map(type, arrays)) != {np.ndarray}:
        return None
    shapes = set(map(_shape, arrays))
    if len(shapes) != 1:
        return None
    (shape,) = shapes
    if position:
        fits = len(shape) == 2 and shape[0] == t and shape[1] >= 2
    else:
        fits = len(shape) >= 1 and math.prod(shape) == t  # [T] or nuScenes' [T, 1]
    if not fits or not set(map(_dtype, arrays)) <= (_FLOATS if position else _FLOATS_OR_BOOL):
        return None
    return len(arrays) * math.prod(shape)


def _stacked_states(tracks, n: int, t: int, budget: _Budget):
    """({x, y, heading, length, width} float32 [N, T], valid [N, T]) for all tracks at once, or None."""
    if type(tracks) is not dict or n == 0 or set(map(type, tracks.values())) != {dict}:
        return None
    states = [track.get("state") for track in tracks.values()]
    if set(map(type, states)) != {dict}:
        return None
    try:
        fields = list(zip(*map(_state_fields, states)))
    except KeyError:
        return None
    counts = [_field_elements(column, t, name == "position") for name, column in zip(_STATE_KEYS, fields)]
    if None in counts or (budget.limit is not None and budget.left - sum(counts) < 0):
        return None
    budget.charge(None, "tracks", "", count=sum(counts))
    # track after track, each value cast straight to float32: what the reference's float64 detour gives too
    pos, heading, length, width = (np.concatenate(column, dtype=np.float32, casting="same_kind") for column in fields[:4])
    pos = pos.reshape(n, t, -1)
    cols = {"x": np.ascontiguousarray(pos[:, :, 0]), "y": np.ascontiguousarray(pos[:, :, 1]),
            "heading": heading.reshape(n, t), "length": length.reshape(n, t), "width": width.reshape(n, t)}
    return cols, np.concatenate(fields[4]).reshape(n, t) > 0


def _agent_types(tracks: dict, sid, path) -> np.ndarray:
    """[N] AgentType codes of the tracks (after :func:`_stacked_states`, so every track is a dict)."""
    kinds = list(map(_type_or_blank, tracks.values()))
    if set(map(type, kinds)) != {str}:
        kinds = [_text(kind, path, f"tracks.{key}.type", sid) for key, kind in zip(tracks, kinds)]
    return np.array(list(map(AGENT_TYPE.get, kinds, itertools.repeat(AgentType.OTHER))), np.int8)


def _states_per_track(tracks, n: int, t: int, sid, path, budget: _Budget):
    """The field-by-field reference for :func:`_stacked_states` (also the agent types)."""
    cols = {k: np.zeros((n, t), np.float32) for k in ("x", "y", "heading", "length", "width")}
    valid = np.zeros((n, t), bool)
    types = np.zeros(n, np.int8)
    for i, (key, track) in enumerate(tracks.items()):
        state = track["state"]
        pos = _column(state, "position", t, sid, path, key, budget)
        cols["x"][i], cols["y"][i] = pos[:, 0], pos[:, 1]
        for name in ("heading", "length", "width"):
            cols[name][i] = _column(state, name, t, sid, path, key, budget)
        valid[i] = _column(state, "valid", t, sid, path, key, budget) > 0
        types[i] = AGENT_TYPE.get(_text(track.get("type", ""), path, f"tracks.{key}.type", sid), AgentType.OTHER)
    return cols, valid, types


def _lanes_at_once(features, budget: _Budget):
    """(lanes [M_j, 2] float32, lane types, lane ids) of the map's LANE_* features, or None when unusual."""
    if type(features) is not dict or set(map(type, features.values())) - {dict}:
        return None
    kinds = list(map(_type_or_blank, features.values()))
    if set(map(type, kinds)) - {str}:
        return None
    picked = [(key, kind, poly) for (key, feature), kind in zip(features.items(), kinds)
              if kind.startswith("LANE_") and (poly := feature.get("polyline")) is not None]
    if not picked:
        return [], [], []
    keys, kinds, polys = (list(column) for column in zip(*picked))
    if set(map(type, keys)) != {str} or set(map(type, polys)) != {np.ndarray}:
        return None
    shapes = list(map(_shape, polys))
    if set(map(len, shapes)) != {2} or not set(map(_dtype, polys)) <= _FLOATS:
        return None
    rows, widths = list(map(_first, shapes)), set(map(_second, shapes))
    if min(widths) < 2:
        return None
    if 0 in rows:  # an empty polyline is no lane
        keep = [j for j, count in enumerate(rows) if count]
        keys, kinds, polys, rows = ([column[j] for j in keep] for column in (keys, kinds, polys, rows))
    elements = sum(map(_size, polys))
    if budget.limit is not None and budget.left - elements < 0:
        return None
    budget.charge(None, "map_features", "", count=elements)
    dtypes = set(map(_dtype, polys))
    if dtypes == {np.dtype(np.float32)}:
        lanes = [poly[:, :2] for poly in polys]
    elif polys and len(widths) == 1:
        # one float32 copy of every polyline, each lane a view of its rows (a copy per lane costs more)
        flat = np.concatenate(polys, dtype=np.float32, casting="same_kind")[:, :2]
        ends = np.cumsum(rows).tolist()
        lanes = [flat[start:stop] for start, stop in zip([0, *ends[:-1]], ends)]
    else:
        lanes = [np.asarray(poly, np.float32)[:, :2] for poly in polys]
    return lanes, kinds, keys


def _lanes_one_by_one(features, sid, path, budget: _Budget):
    """The field-by-field reference for :func:`_lanes_at_once`."""
    lanes, lane_types, lane_ids = [], [], []
    for key, feature in features.items():
        kind = _text(feature.get("type", ""), path, "map_features (a type)", sid)
        poly = feature.get("polyline")
        if not kind.startswith("LANE_") or poly is None or len(poly) == 0:
            continue
        budget.charge(poly, f"map_features.{key}.polyline", sid)
        lanes.append(np.asarray(poly, np.float32).reshape(len(poly), -1)[:, :2])
        lane_types.append(kind)
        lane_ids.append(_text(key, path, "map_features (an id)", sid))
    return lanes, lane_types, lane_ids


def scenario_from_scenarionet_dict(d: dict, path="<memory>", max_elements: int | None = None) -> Scenario:
    """Map a loaded ScenarioNet scenario dict onto the contract (validated).

    ``max_elements`` bounds the array elements the mapping may allocate (:func:`read_scenarionet` sets
    it from the file's size); None for dicts made in memory.
    """
    if not isinstance(d, dict) or "tracks" not in d or "metadata" not in d:
        keys = sorted(k for k in d if isinstance(k, str))[:8] if isinstance(d, dict) else type(d).__name__
        raise InputError(path, f"not a ScenarioNet scenario (expected keys tracks, metadata; found {keys})")
    meta = d["metadata"]
    sid = _text(meta.get("scenario_id") or meta.get("id") or d.get("id") or "", path, "metadata.scenario_id")
    budget = _Budget(path, max_elements)
    dataset = _text(meta.get("dataset", "unknown"), path, "metadata.dataset", sid)
    if "ts" not in meta:
        raise ScenarioError(path, "metadata has no 'ts' timestamps", scenario_id=sid, field="metadata.ts")
    budget.charge(meta["ts"], "metadata.ts", sid)
    ts = np.asarray(meta["ts"], np.float64)
    dt = median_dt(ts, path, None, sid)
    t = int(ts.size)
    tracks = d["tracks"]
    ids = [k if type(k) is str else _text(k, path, "tracks (an id)", sid) for k in tracks]
    n = len(ids)
    budget.charge(None, "tracks", sid, count=6 * n * t)
    stacked = _stacked_states(tracks, n, t, budget)
    if stacked is None:
        cols, valid, types = _states_per_track(tracks, n, t, sid, path, budget)
    else:
        (cols, valid), types = stacked, _agent_types(tracks, sid, path)
    sdc = _text(meta.get("sdc_id"), path, "metadata.sdc_id", sid)
    ego = ids.index(sdc) if sdc in ids else None
    features = d.get("map_features", {})
    lanes = _lanes_at_once(features, budget)
    if lanes is None:
        lanes = _lanes_one_by_one(features, sid, path, budget)
    lanes, lane_types, lane_ids = lanes
    lights = {}
    for key, dyn in d.get("dynamic_map_states", {}).items():
        if _text(dyn.get("type", "TRAFFIC_LIGHT"), path, "dynamic_map_states (a type)", sid) != "TRAFFIC_LIGHT":
            continue
        light_id = _text(dyn.get("lane", key), path, "dynamic_map_states (a lane id)", sid)
        states = dyn.get("state", {}).get("object_state", [])
        budget.charge(None, f"dynamic_map_states.{light_id}", sid, count=2 * t + 2)
        raw = np.full(t, NOT_OBSERVED, np.int16)
        codes = [NOT_OBSERVED if s is None else SIGNAL_CODE.get(s, 0) if isinstance(s, str) else 0
                 for s in list(states[:t])]
        raw[: len(codes)] = codes
        stop = dyn.get("stop_point", (np.nan, np.nan))
        budget.charge(stop, f"dynamic_map_states.{light_id}.stop_point", sid)
        lights[light_id] = (np.asarray(stop, np.float64).reshape(-1)[:2], raw)
    light_ids = sorted(lights, key=sort_key)
    lights_raw = np.stack([lights[k][1] for k in light_ids]) if light_ids else np.zeros((0, t), np.int16)
    scenario = Scenario(
        id=sid, source="sumo" if dataset == "sumo" else f"scenarionet:{dataset}",  # the contract's name for SUMO
        dt=dt, agent_ids=np.array(ids, dtype=str), agent_types=types,
        valid=valid, ego=ego, lanes=lanes, lane_types=lane_types,
        lights_pos=np.array([lights[k][0] for k in light_ids], np.float32).reshape(-1, 2),
        lights_state=light_states(lights_raw), lights_raw=lights_raw,
        meta={"file": os.fspath(path), "record": None, "dataset": dataset,
              "version": _text(d.get("version", ""), path, "version", sid),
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
        return scenario_from_scenarionet_dict(d, path, max_elements=os.path.getsize(path) + (1 << 20))
    except InputError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
        detail = str(exc) if len(str(exc)) <= 200 else str(exc)[:197] + "..."
        raise InputError(path, f"malformed ScenarioNet scenario ({type(exc).__name__}: {detail})") from None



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
