"""The all-at-once ScenarioNet mapping gives what the field-by-field reference gives, or steps aside for it."""

import copy
import dataclasses
import os

import numpy as np
import pytest

from vgtraj.sources import safe_pickle
from vgtraj.sources import scenarionet as sn
from vgtraj.sources.womd import synthetic_scenario


def same(a, b, where=""):
    """Equal values, dtypes, shapes and memory layout, recursively."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert (a.dtype, a.shape, a.strides) == (b.dtype, b.shape, b.strides), where
        assert a.tobytes() == b.tobytes(), where
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{where}[{i}]")
    elif isinstance(a, dict):
        assert type(b) is dict and list(a) == list(b), where
        for k in a:
            same(a[k], b[k], f"{where}.{k}")
    else:
        assert type(a) is type(b) and a == b, (where, a, b)


def outcome(d: dict, limit=None):
    """The mapped scene, or (error type, message) when the mapping refuses it."""
    try:
        return sn.scenario_from_scenarionet_dict(copy.deepcopy(d), "x.pkl", max_elements=limit)
    except Exception as exc:
        return type(exc).__name__, str(exc)


def assert_like_the_reference(d: dict, monkeypatch, limit=None):
    """The mapping of ``d`` equals, field for field (or error for error), the field-by-field reference's."""
    got = outcome(d, limit)
    with monkeypatch.context() as m:
        m.setattr(sn, "_stacked_states", lambda *args: None)
        m.setattr(sn, "_lanes_at_once", lambda *args: None)
        want = outcome(d, limit)
    if isinstance(want, tuple):
        assert got == want
    else:
        for f in dataclasses.fields(want):
            same(getattr(got, f.name), getattr(want, f.name), f.name)
    return got


def takes_fast_path(d: dict) -> bool:
    t, n, budget = len(d["metadata"]["ts"]), len(d["tracks"]), sn._Budget("x.pkl", None)
    return (sn._stacked_states(d["tracks"], n, t, budget) is not None
            and sn._lanes_at_once(d["map_features"], budget) is not None)


def nuscenes_like() -> dict:
    """A converted synthetic scene stored the way nuScenes pickles are: float64, sizes as [T, 1], valid as floats."""
    d = sn.scenario_to_scenarionet_dict(synthetic_scenario(3, num_agents=30, num_frames=40, num_lanes=50))
    for track in d["tracks"].values():
        state = track["state"]
        for key in ("position", "heading", "valid"):
            state[key] = state[key].astype(np.float64)
        for key in ("length", "width"):
            state[key] = state[key].astype(np.float64)[:, None]
    for feature in d["map_features"].values():
        feature["polyline"] = np.column_stack([feature["polyline"], np.ones(len(feature["polyline"]))])
    return d


@pytest.mark.parametrize("make", [
    lambda: sn.scenario_to_scenarionet_dict(synthetic_scenario(1, num_agents=40, num_frames=30, num_lanes=60)),
    nuscenes_like,
], ids=["float32", "nuscenes-like"])
def test_usual_arrays_take_the_fast_path_and_match_the_reference(make, monkeypatch):
    d = make()
    assert takes_fast_path(d)  # these are the arrays real scenes hold
    assert_like_the_reference(d, monkeypatch)


def test_mixed_dtypes_and_empty_polylines_match_the_reference(monkeypatch):
    d = nuscenes_like()
    keys, lanes = list(d["tracks"]), list(d["map_features"])
    d["tracks"][keys[1]]["state"]["position"] = d["tracks"][keys[1]]["state"]["position"].astype(np.float32)
    d["tracks"][keys[2]]["state"]["valid"] = d["tracks"][keys[2]]["state"]["valid"] > 0
    d["tracks"][keys[3]]["state"]["heading"] = d["tracks"][keys[3]]["state"]["heading"].astype(">f8")
    d["tracks"][keys[4]]["state"]["heading"][3] = np.nan  # where it is valid: refused, naming agent and frame
    d["map_features"][lanes[0]]["polyline"] = np.zeros((0, 3))
    d["map_features"][lanes[1]]["polyline"] = d["map_features"][lanes[1]]["polyline"].astype(np.float32)
    d["map_features"][lanes[2]]["type"] = "ROAD_LINE_BROKEN_SINGLE_WHITE"
    d["map_features"]["extra"] = {"type": "LANE_SURFACE_STREET", "polyline": np.arange(8.0).reshape(4, 2)}
    assert takes_fast_path(d)
    assert isinstance(assert_like_the_reference(d, monkeypatch), tuple)
    d["tracks"][keys[4]]["state"]["valid"][3] = 0
    assert not isinstance(assert_like_the_reference(d, monkeypatch), tuple)


@pytest.mark.parametrize("spoil", [
    lambda d, k, lane: d["tracks"][k]["state"].__setitem__("heading", d["tracks"][k]["state"]["heading"].tolist()),
    lambda d, k, lane: d["tracks"][k]["state"].__setitem__("length", d["tracks"][k]["state"]["length"].astype(np.int32)),
    lambda d, k, lane: d["tracks"][k]["state"].__setitem__("position", d["tracks"][k]["state"]["position"][:, None]),
    lambda d, k, lane: d["tracks"][k]["state"].__setitem__("width", d["tracks"][k]["state"]["width"][:-1]),
    lambda d, k, lane: d["tracks"][k]["state"].pop("valid"),
    lambda d, k, lane: d["tracks"][k].__setitem__("type", ["VEHICLE"]),
    lambda d, k, lane: d["map_features"][lane].__setitem__("polyline", d["map_features"][lane]["polyline"].tolist()),
    lambda d, k, lane: d["map_features"][lane].__setitem__("polyline", d["map_features"][lane]["polyline"].ravel()),
    lambda d, k, lane: d["map_features"][lane].__setitem__("type", {"a": 1}),
    lambda d, k, lane: d["map_features"].__setitem__(7, d["map_features"].pop(lane)),
], ids=["list", "int-dtype", "3-d-position", "short-width", "no-valid", "list-type", "list-polyline",
        "flat-polyline", "dict-lane-type", "int-lane-id"])
def test_unusual_fields_leave_it_to_the_reference(spoil, monkeypatch):
    d = nuscenes_like()
    spoil(d, list(d["tracks"])[4], list(d["map_features"])[5])
    assert_like_the_reference(d, monkeypatch)


def test_a_spent_budget_is_reported_where_the_reference_reports_it(monkeypatch):
    d = nuscenes_like()  # needs ~20k elements: tracks, then their states, then lanes, then lights
    refused = [isinstance(assert_like_the_reference(d, monkeypatch, limit), tuple) for limit in range(0, 22000, 200)]
    assert refused[0] and not refused[-1]


def test_real_scenes_map_identically_on_both_paths(real_data, monkeypatch):
    for path in sorted(real_data.glob("*.pkl")):
        d = safe_pickle.load(path)
        assert takes_fast_path(d), path.name
        for limit in (os.path.getsize(path) + (1 << 20), 20000, 200000):
            assert_like_the_reference(d, monkeypatch, limit)
