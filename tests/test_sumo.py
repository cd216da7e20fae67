"""SUMO scenes generated here (small networks, short warm-up), read back through the ScenarioNet reader."""

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from vgtraj.errors import VgtrajError
from vgtraj.scenario import AgentType, LightState
from vgtraj.sources.scenarionet import read_scenarionet, safe_load_pickle
from vgtraj.sources.sumo import SumoConfig, generate_scenes, load_config

QUICK = Path(__file__).resolve().parents[1] / "conf" / "sumo" / "quick.yaml"
SEED = 7
KEYS = {"id", "version", "length", "tracks", "dynamic_map_states", "map_features", "metadata"}
STATE_KEYS = {"position", "heading", "velocity", "length", "width", "height", "valid"}


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    out = tmp_path_factory.mktemp("sumo")
    paths = generate_scenes(out, networks=2, scenes_per_network=2, seconds=10.0, seed=SEED, config=QUICK,
                            workers=2, progress=False)
    return out, paths


@pytest.fixture(scope="module")
def scenes(db):
    return [read_scenarionet(p) for p in db[1]]


def _speed(s):
    """Per-frame speed (m/s) from box centres, and where it is defined (valid on both frames)."""
    v = np.hypot(np.diff(s.x, axis=1), np.diff(s.y, axis=1)) / s.dt
    return v, s.valid[:, 1:] & s.valid[:, :-1]


def test_writes_a_scenarionet_database(db):
    out, paths = db
    assert len(paths) == 4 and all(p.name.startswith("sd_sumo_") for p in paths)
    summary = safe_load_pickle(out / "dataset_summary.pkl")
    mapping = safe_load_pickle(out / "dataset_mapping.pkl")
    assert sorted(summary) == sorted(p.name for p in paths) and set(mapping.values()) == {""}
    assert not list(out.glob("*.tmp")) and not list(out.glob(".*"))
    for p in paths:
        d = safe_load_pickle(p)  # the restricted unpickler: builtins and numpy only
        assert set(d) == KEYS and d["metadata"]["dataset"] == "sumo" and d["id"] == d["metadata"]["scenario_id"]
        t = d["length"]
        assert d["metadata"]["ts"].shape == (t,) and d["metadata"]["sdc_id"] in d["tracks"]
        assert summary[p.name]["sdc_id"] == d["metadata"]["sdc_id"]
        for track in d["tracks"].values():
            st = track["state"]
            assert set(st) == STATE_KEYS and track["type"] in ("VEHICLE", "CYCLIST")
            assert st["position"].shape == (t, 3) and st["velocity"].shape == (t, 2) and st["valid"].dtype == bool
            assert all(st[k].dtype == np.float32 for k in STATE_KEYS - {"valid"})
            ok = st["valid"]
            assert not st["position"][~ok].any() and (st["length"][ok] > 0).all()
            # the velocity (speed along the heading) agrees with how the box centre moves
            both = ok[1:] & ok[:-1]
            if both.any():
                moved = np.diff(st["position"][:, :2], axis=0)[both] / 0.1
                mid = (st["velocity"][1:] + st["velocity"][:-1])[both] / 2
                assert np.median(np.abs(moved - mid)) < 0.3  # turns at junctions deviate, most frames agree
                assert np.hypot(*moved.T).max() < 30  # no lane-change or teleport jumps between valid frames
        lanes = [light["lane"] for light in d["dynamic_map_states"].values()]
        assert len(set(lanes)) == len(lanes), "one light per incoming lane"
        for light in d["dynamic_map_states"].values():
            assert light["type"] == "TRAFFIC_LIGHT" and light["lane"] in d["map_features"]
            lane_end = d["map_features"][light["lane"]]["polyline"][-1]
            np.testing.assert_allclose(light["stop_point"], lane_end, atol=1e-3)  # stop point = end of lane
            assert len(light["state"]["object_state"]) == t and light["stop_point"].shape == (3,)
            assert all(s.startswith("LANE_STATE_") for s in light["state"]["object_state"])
        assert all(f["type"].startswith("LANE_") and f["polyline"].shape[1] == 3 for f in d["map_features"].values())


def test_scenes_pass_the_contract(scenes):
    for s in scenes:
        assert s.source == "sumo" and s.dt == pytest.approx(0.1) and s.num_frames == 100
        assert s.valid[s.ego].all(), "the ego is valid for the whole window"
        assert s.num_lights > 0 and len(s.lanes) > 0
        v, both = _speed(s)
        assert v[both].max() < 30
        near = np.hypot(s.x[:, 50] - s.x[s.ego, 50], s.y[:, 50] - s.y[s.ego, 50]) <= 50
        assert (near & s.valid[:, 50]).sum() - 1 >= 4, "the ego has enough traffic around it"
        assert any(lid.startswith(":") for lid in s.meta["lane_ids"]), "junction lanes are included"
        steps = [np.hypot(*np.diff(lane, axis=0).T) for lane in s.lanes if len(lane) > 1]
        assert np.concatenate(steps).max() <= 1.01, "lane centre lines are resampled to 1 m"
    egos = {(s.id.split("-")[1], s.ego_id) for s in scenes}  # id = seed-network-scene
    assert len(egos) == len(scenes), "scenes of one network are cut around different egos"


def test_box_sizes_and_types_vary(scenes):
    lengths = np.concatenate([s.length[s.valid] for s in scenes])
    assert len(np.unique(np.round(lengths, 2))) >= 8 and lengths.min() < 2.6 and lengths.max() > 8
    types = np.concatenate([s.agent_types for s in scenes])
    assert (types == AgentType.VEHICLE).any() and (types == AgentType.CYCLIST).any()


def test_signals_change_state(scenes):
    changing = sum(int((np.diff(s.lights_state, axis=1) != 0).any(axis=1).sum()) for s in scenes)
    states = set(np.concatenate([s.lights_state.ravel() for s in scenes]).tolist())
    assert changing >= 2 and {LightState.RED, LightState.GREEN} <= states


def test_a_vehicle_stops_at_a_red_stop_point_with_its_centre_behind_it(scenes):
    """Front bumper at the stop line, standing still, light red; the box centre is L/2 behind it."""
    found = 0
    for s in scenes:
        v, both = _speed(s)
        still = both & (v < 0.2)
        fx = s.x + s.length / 2 * np.cos(s.heading)  # front bumper from centre + math heading
        fy = s.y + s.length / 2 * np.sin(s.heading)
        for k in range(s.num_lights):
            red = (s.lights_state[k] == LightState.RED)[1:]
            px, py = s.lights_pos[k]
            gap = np.hypot(fx[:, 1:] - px, fy[:, 1:] - py)
            stopped = still & red[None] & (gap < 3.0)
            for i, f in np.argwhere(stopped):
                ahead = (px - s.x[i, f + 1]) * np.cos(s.heading[i, f + 1]) + (py - s.y[i, f + 1]) * np.sin(
                    s.heading[i, f + 1])
                assert s.length[i, f + 1] / 2 - 0.5 < ahead < s.length[i, f + 1] / 2 + 3.0
                found += 1
    assert found > 0


def test_some_vehicle_turns(scenes):
    turned = 0
    for s in scenes:
        for i in range(s.num_agents):
            h = np.unwrap(s.heading[i][s.valid[i]])
            turned += bool(len(h) and abs(h[-1] - h[0]) > np.radians(60))
    assert turned > 0


def test_centres_lie_on_straight_lane_centre_lines_with_matching_heading(scenes):
    """On ordinary (straight) lanes a driving vehicle's box centre is on the lane line, heading along it."""
    on_lane, moving = 0, 0
    for s in scenes:
        segs = [lane[[0, -1]] for lane, lid in zip(s.lanes, s.meta["lane_ids"]) if not lid.startswith(":")]
        a = np.array([g[0] for g in segs], np.float64)
        d = np.array([g[1] - g[0] for g in segs], np.float64)
        seg_len = np.linalg.norm(d, axis=1)
        keep = seg_len > 5
        a, d, seg_len = a[keep], d[keep] / seg_len[keep, None], seg_len[keep]
        v, both = _speed(s)
        idx = np.argwhere(both & (v > 3.0))[::7]
        p = np.stack([s.x[idx[:, 0], idx[:, 1]], s.y[idx[:, 0], idx[:, 1]]], axis=1).astype(np.float64)
        h = s.heading[idx[:, 0], idx[:, 1]]
        rel = p[:, None, :] - a[None]
        along = (rel * d[None]).sum(-1)
        lateral = np.abs(rel[..., 0] * d[None, :, 1] - rel[..., 1] * d[None, :, 0])
        inside = (along > 0) & (along < seg_len[None])
        aligned = np.cos(h[:, None] - np.arctan2(d[:, 1], d[:, 0])[None]) > np.cos(np.radians(5))
        on_lane += int((inside & aligned & (lateral < 0.3)).any(axis=1).sum())
        moving += len(idx)
    assert moving > 50 and on_lane / moving > 0.6


def test_same_seed_gives_identical_scenes(db, tmp_path):
    out, paths = db
    again = generate_scenes(tmp_path, networks=1, scenes_per_network=2, seconds=10.0, seed=SEED, config=QUICK,
                            workers=1, progress=False)
    assert [p.name for p in again] == [p.name for p in paths[:2]]
    for a, b in zip(again, paths):
        assert a.read_bytes() == b.read_bytes()
    first, second = safe_load_pickle(again[0]), safe_load_pickle(paths[0])
    np.testing.assert_array_equal(first["tracks"][first["metadata"]["sdc_id"]]["state"]["position"],
                                  second["tracks"][second["metadata"]["sdc_id"]]["state"]["position"])


def test_presets_and_bad_config(tmp_path):
    root = QUICK.parent
    assert asdict(load_config(root / "default.yaml")) == asdict(SumoConfig()), "default.yaml lists the defaults"
    dense = load_config(root / "dense.yaml", seed=3)
    assert dense.demand["period"] == [0.4, 0.6] and dense.demand["num_vtypes"] == 40 and dense.seed == 3
    bad = tmp_path / "bad.yaml"
    bad.write_text("demand:\n  perod: [0.4, 0.5]\n")
    with pytest.raises(VgtrajError, match="perod"):
        load_config(bad)
    bad.write_text("net_kinds: [hexagon]\n")
    with pytest.raises(VgtrajError, match="hexagon"):
        load_config(bad)


def test_presets_resolve_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # outside the checkout: the name must not depend on the working folder
    assert asdict(load_config("dense", seed=3)) == asdict(load_config(QUICK.parent / "dense.yaml", seed=3))
    assert asdict(load_config("quick")) == asdict(load_config(QUICK))
    with pytest.raises(VgtrajError, match="no such sumo preset.*dense"):
        load_config("denser")


def test_cli_bad_preset_is_one_line(tmp_path, capsys):
    from vgtraj.cli import main

    code = main(["sumo", "--out", str(tmp_path / "o"), "--config", str(tmp_path / "missing.yaml")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("vgtraj sumo: error:") and "missing.yaml" in err and "\n" not in err


def test_teleported_vehicles_are_invalid_from_the_teleport_on(tmp_path):
    """A gridlocked grid (a departure every 0.1 s, teleport after 2 s stuck) makes SUMO teleport vehicles."""
    paths = generate_scenes(tmp_path, networks=1, scenes_per_network=2, seconds=10.0, seed=3, config=QUICK,
                            progress=False, net_kinds=["grid"], demand={"period": [0.1, 0.1]}, time_to_teleport=2.0,
                            min_neighbors=2)
    ended = 0
    for p in paths:
        d = safe_load_pickle(p)
        for vid, why in d["metadata"]["ended_tracks"].items():
            valid = d["tracks"][vid]["state"]["valid"]
            first, last = np.flatnonzero(valid)[[0, -1]]
            assert why in ("teleport", "yaw_jump") and valid[first:last + 1].all() and not valid[-1]
            assert vid != d["metadata"]["sdc_id"]
            ended += why == "teleport"
    assert ended > 0


def test_a_failing_network_is_a_clear_error(tmp_path):
    with pytest.raises(VgtrajError, match=r"SUMO network 0 \(seed 0\): netgenerate \(grid\) failed"):
        generate_scenes(tmp_path, networks=1, seed=0, progress=False, net_kinds=["grid"], net={"grid_number": [1, 1]})
    assert not list(tmp_path.glob("*.pkl"))
