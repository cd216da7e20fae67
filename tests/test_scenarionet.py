"""ScenarioNet pickles: the restricted unpickler, the dict -> Scenario mapping, database folders."""

import collections
import importlib.util
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from vgtraj.errors import InputError
from vgtraj.scenario import AgentType, LightState, ScenarioError
from vgtraj.sources import (
    iter_scenarios,
    read_scenarionet,
    safe_load_pickle,
    safe_pickle,
    scenario_from_scenarionet_dict,
)
from vgtraj.sources.scenarionet import scenario_to_scenarionet_dict
from vgtraj.sources.womd import synthetic_scenario

DATA = Path(__file__).parent / "data"


def scene_dict(frames=5):
    """A hand-made ScenarioNet scene: ego vehicle, a pedestrian, a traffic cone; one lane, one light."""
    t = frames

    def track(kind, x0, length, width, valid=None):
        pos = np.zeros((t, 3), np.float32)
        pos[:, 0] = x0 + np.arange(t)
        return {"type": kind, "state": {"position": pos, "heading": np.full(t, 0.25, np.float32),
                                        "length": np.full(t, length, np.float32), "width": np.full(t, width, np.float32),
                                        "valid": np.ones(t, bool) if valid is None else valid}}

    return {
        "id": "sd_test_0001", "version": "test", "length": t,
        "metadata": {"ts": np.arange(t) * 0.1, "sdc_id": "ego", "dataset": "testset", "scenario_id": "scene-7"},
        "tracks": {"ego": track("VEHICLE", 0, 4.6, 1.9), "p1": track("PEDESTRIAN", 5, 0.6, 0.6),
                   "cone": track("TRAFFIC_CONE", 9, 0.3, 0.3, valid=np.arange(t) % 2 == 0)},
        "map_features": {"10": {"type": "LANE_SURFACE_STREET", "polyline": np.array([[0, 0, 1], [5, 1, 1]], np.float32)},
                         "11": {"type": "ROAD_LINE_SOLID_SINGLE_WHITE", "polyline": np.zeros((3, 2))},
                         "12": {"type": "CROSSWALK", "polygon": np.zeros((4, 2))}},
        "dynamic_map_states": {"10": {"type": "TRAFFIC_LIGHT", "lane": 10, "stop_point": np.array([5.0, 1.0, 0.0]),
                                      "state": {"object_state": ["LANE_STATE_STOP", None, "LANE_STATE_ARROW_GO",
                                                                 "LANE_STATE_FLASHING_CAUTION", "LANE_STATE_UNKNOWN"]}}},
    }


def test_dict_maps_onto_scenario():
    s = scenario_from_scenarionet_dict(scene_dict(), "mem.pkl")
    assert (s.id, s.source, s.dt, s.ego_id) == ("scene-7", "scenarionet:testset", 0.1, "ego")
    assert s.agent_types.tolist() == [AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.OTHER]
    np.testing.assert_allclose(s.x[1], 5 + np.arange(5))
    assert s.valid[2].tolist() == [True, False, True, False, True] and s.x[2, 1] == 0  # invalid values zeroed
    assert s.lane_types == ["LANE_SURFACE_STREET"] and s.lanes[0].tolist() == [[0, 0], [5, 1]]
    assert s.lights_pos.tolist() == [[5, 1]]
    u, r, y, g = LightState.UNKNOWN, LightState.RED, LightState.YELLOW, LightState.GREEN
    assert s.lights_state.tolist() == [[r, u, g, y, u]] and s.lights_raw.tolist() == [[4, -1, 3, 8, 0]]
    d = scene_dict()
    d["metadata"]["dataset"] = "sumo"  # vgtraj's SUMO source writes ScenarioNet pickles
    assert scenario_from_scenarionet_dict(d).source == "sumo"


@pytest.mark.parametrize("protocol", [2, 4, 5])
def test_pickle_protocols_load(tmp_path, protocol):
    d = scene_dict()
    d["metadata"]["extra"] = collections.defaultdict(list, {"n": [np.float32(1.5), np.int64(3)]})
    path = tmp_path / "sd_test.pkl"
    path.write_bytes(pickle.dumps(d, protocol=protocol))
    s = read_scenarionet(path)
    assert s.num_agents == 3 and s.meta["file"] == str(path)


def _reference_object():
    spec = importlib.util.spec_from_file_location("numpy1_reference", DATA / "numpy1_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.reference_object()


def assert_same(got, want, where="root"):
    """Same types, keys, order, values, dtypes, shapes and memory layout all the way down."""
    assert type(got) is type(want), (where, type(got), type(want))
    if isinstance(want, np.ndarray):
        assert (got.dtype, got.shape) == (want.dtype, want.shape), where
        fortran = want.flags.f_contiguous and not want.flags.c_contiguous  # numpy pickles these column-major
        assert got.flags.f_contiguous if fortran else got.flags.c_contiguous, where
        assert got.flags.writeable and got.flags.owndata, where
        if want.dtype in (np.longdouble, np.clongdouble):  # 80-bit values padded with arbitrary bytes
            assert np.array_equal(got, want), where
        else:
            assert got.tobytes(order="A") == want.tobytes(order="A"), where
    elif isinstance(want, np.generic):
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes(), where
    elif isinstance(want, dict):
        assert list(got) == list(want), where
        assert getattr(got, "default_factory", None) is getattr(want, "default_factory", None), where
        for key in want:
            assert_same(got[key], want[key], f"{where}/{key}")
    elif isinstance(want, (list, tuple)):
        assert len(got) == len(want), where
        for i, (a, b) in enumerate(zip(got, want)):
            assert_same(a, b, f"{where}[{i}]")
    else:
        assert got == want, (where, got, want)


@pytest.mark.parametrize("engine", ["auto", "python"])
@pytest.mark.parametrize("protocol", [2, 4, 5])
def test_numpy1_pickles_load_exactly(engine, protocol):
    """Files written by numpy 1.26 (numpy.core names; see tests/data/numpy1_reference.py)."""
    got = safe_pickle.load(DATA / f"numpy1-proto{protocol}.pickle", engine=engine)
    assert_same(got, _reference_object())


@pytest.mark.parametrize("engine", ["auto", "python"])
@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_numpy2_pickles_load_exactly(tmp_path, engine, protocol):
    """The installed numpy's own pickles (numpy._core names on numpy 2) of every admitted kind."""
    want = _reference_object()
    path = tmp_path / "ref.pkl"
    path.write_bytes(pickle.dumps(want, protocol=protocol))
    assert_same(safe_pickle.load(path, engine=engine), want)


def test_real_scenes_load_exactly_as_numpy_loads_them(real_data):
    for path in sorted(real_data.glob("*.pkl")):
        with open(path, "rb") as f:
            want = pickle.load(f)  # the shared scenes are known files: the plain unpickler is the reference
        for engine in ("auto", "python"):
            assert_same(safe_pickle.load(path, engine=engine), want, path.name)


class _Hostile:
    """Pickles as a call of ``func(*args)``, the way a malicious scene file would."""

    def __init__(self, func, args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def test_classic_os_system_pickle_is_refused_before_it_runs(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "sd_evil.pkl"
    path.write_bytes(f"cos\nsystem\n(S'touch {marker}'\ntR.".encode())  # protocol 0: os.system("touch ...")
    with pytest.raises(InputError, match=r"sd_evil.pkl: refused to unpickle global os\.system.*nothing was run"):
        safe_load_pickle(path)
    assert not marker.exists()
    assert pickle.loads(path.read_bytes()) == 0 and marker.exists()  # the payload is live: the test can fail


@pytest.mark.parametrize("which", ["system", "call", "exec", "eval"])
def test_hostile_objects_inside_a_scene_are_refused(tmp_path, which):
    import subprocess

    marker = tmp_path / "pwned"
    func, args = {"system": (os.system, (f"touch {marker}",)), "call": (subprocess.call, (["touch", str(marker)],)),
                  "exec": (exec, (f"open({str(marker)!r}, 'w').close()",)),
                  "eval": (eval, (f"__import__('os').system('touch {marker}')",))}[which]
    d = scene_dict()
    d["metadata"]["payload"] = _Hostile(func, args)
    path = tmp_path / "sd_evil.pkl"
    path.write_bytes(pickle.dumps(d, protocol=4))
    with pytest.raises(InputError, match=rf"sd_evil.pkl: refused to unpickle global \S*\.{func.__name__}:"):
        read_scenarionet(path)
    assert not marker.exists()


def test_garbled_pickle_is_an_input_error(tmp_path):
    path = tmp_path / "sd_cut.pkl"
    path.write_bytes(pickle.dumps(scene_dict(), protocol=4)[:300])
    with pytest.raises(InputError, match="sd_cut.pkl: not a readable pickle"):
        read_scenarionet(path)


@pytest.mark.parametrize("breakage, match", [
    (lambda d: d["tracks"]["p1"]["state"]["position"].__setitem__((2, 0), np.nan), r"field x: non-finite.*p1 at frame 2"),
    (lambda d: d["tracks"]["p1"]["state"]["width"].__setitem__(1, 0.0), r"field width: non-positive box size"),
    (lambda d: d["tracks"]["ego"]["state"]["valid"].__setitem__(slice(None), False), r"field ego: ego ego is never valid"),
    (lambda d: d["metadata"].__setitem__("sdc_id", "nobody"), r"field ego: metadata.sdc_id 'nobody'"),
    (lambda d: d["tracks"]["p1"]["state"].__setitem__("heading", np.zeros(3)), r"field heading: .*length mismatch"),
    (lambda d: d["metadata"].pop("ts"), r"field metadata.ts"),
])
def test_bad_scenes_name_scene_and_field(tmp_path, breakage, match):
    d = scene_dict()
    breakage(d)
    path = tmp_path / "sd_bad.pkl"
    path.write_bytes(pickle.dumps(d))
    with pytest.raises(ScenarioError, match=rf"sd_bad.pkl: scenario scene-7, {match}"):
        read_scenarionet(path)


def test_database_folder_skips_indices_and_recurses_sorted(tmp_path):
    db = tmp_path / "db"
    (db / "part_b").mkdir(parents=True)
    (db / "part_a").mkdir()
    for name in ("dataset_summary.pkl", "dataset_mapping.pkl", "part_a/dataset_summary.pkl"):
        (db / name).write_bytes(pickle.dumps({"sd_x.pkl": "part_a"}))
    for folder, seed in (("part_b", 1), ("part_a", 2), ("part_a", 3)):
        s = synthetic_scenario(seed, num_agents=4, num_frames=6, num_lanes=2, num_lights=1)
        s.source = "scenarionet:waymo"
        (db / folder / f"sd_waymo_{s.id}.pkl").write_bytes(pickle.dumps(scenario_to_scenarionet_dict(s)))
    (db / "README.md").write_text("# not a scene\n")
    counts = {}
    scenes = list(iter_scenarios([db], counts=counts))
    files = [os.path.relpath(s.meta["file"], db) for s in scenes]
    assert files == sorted(files) and len(files) == 3 and all(f.startswith("part_") for f in files)
    assert counts["ignored"] == 4 and counts["scenarios"] == 3
    assert {s.source for s in scenes} == {"scenarionet:waymo"}
    with pytest.raises(InputError, match="database index, not a scene"):
        read_scenarionet(db / "dataset_summary.pkl")


def test_scenario_to_dict_round_trip():
    a = synthetic_scenario(5, num_agents=7, num_frames=9, num_lanes=3, num_lights=2)
    b = scenario_from_scenarionet_dict(pickle.loads(pickle.dumps(scenario_to_scenarionet_dict(a))))
    for name in ("x", "y", "heading", "length", "width", "valid", "agent_types", "lights_pos", "lights_raw"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert (a.id, a.dt, a.ego, a.lane_types) == (b.id, b.dt, b.ego, b.lane_types)


def test_format_is_detected_by_content_not_name(tmp_path):
    misnamed = tmp_path / "scene.tfrecord"
    misnamed.write_bytes(pickle.dumps(scene_dict(), protocol=5))
    (s,) = iter_scenarios(str(misnamed))
    assert s.source == "scenarionet:testset" and s.meta["file"] == str(misnamed)
