"""Real Waymo and nuScenes scenes (VGTRAJ_REAL_DATA): physical properties, and WOMD == ScenarioNet."""

import json

import numpy as np
import pytest

from vgtraj.cli import main
from vgtraj.scenario import AgentType, LightState
from vgtraj.sources import iter_scenarios, read_scenarionet, read_womd, write_womd_tfrecord

WAYMO = "waymo_2a1e44d405a6833f.pkl"


@pytest.fixture(scope="module")
def scenes(real_data):
    found = list(iter_scenarios([real_data]))
    assert len(found) == 5
    return found


def test_ten_hertz_and_ego_valid_throughout(scenes):
    for s in scenes:
        assert s.dt == pytest.approx(0.1, abs=1e-3), s.id
        assert s.valid[s.ego].all(), s.id
        assert s.agent_types[s.ego] == AgentType.VEHICLE
        assert (s.length[s.ego] > s.width[s.ego]).all(), s.id  # nuScenes' swapped ego box is fixed


def test_speeds_from_position_differences_are_physical(scenes):
    for s in scenes:
        both = s.valid[:, 1:] & s.valid[:, :-1]
        speed = np.hypot(np.diff(s.x, axis=1), np.diff(s.y, axis=1)) / s.dt
        assert both.sum() > 1000, s.id
        assert speed[both].max() < 60, (s.id, speed[both].max())
        ego_speed = speed[s.ego][both[s.ego]]
        assert ego_speed.max() > 1.0, s.id  # every scene has the ego moving at some point


def test_vehicle_sizes_are_plausible(scenes):
    for s in scenes:
        cars = (s.agent_types == AgentType.VEHICLE)[:, None] & s.valid
        length, width = s.length[cars], s.width[cars]
        assert np.median(length) == pytest.approx(4.6, abs=1.2) and np.median(width) == pytest.approx(1.9, abs=0.4)
        assert length.max() < 25 and width.max() < 4.5 and (length >= width * 0.8).mean() > 0.95, s.id
        walkers = (s.agent_types == AgentType.PEDESTRIAN)[:, None] & s.valid
        if walkers.any():
            assert s.length[walkers].max() < 2.0, s.id


def test_waymo_scene_has_signal_states_at_stop_points_near_lanes(scenes):
    (waymo,) = [s for s in scenes if s.source == "scenarionet:waymo"]
    assert waymo.id == "2a1e44d405a6833f" and waymo.num_lights == 8
    assert (waymo.lights_state == LightState.RED).sum() > 100
    points = np.concatenate(waymo.lanes)
    gaps = [np.hypot(*(points - p).T).min() for p in waymo.lights_pos]
    assert max(gaps) < 2.0  # every stop point lies on a lane centre line
    nuscenes = [s for s in scenes if s.source == "scenarionet:nuscenes"]
    assert len(nuscenes) == 4 and all(s.num_lights == 0 for s in nuscenes)


def test_womd_and_scenarionet_readers_agree_on_the_same_scene(real_data, tmp_path):
    a = read_scenarionet(real_data / WAYMO)
    write_womd_tfrecord(tmp_path / "waymo.tfrecord", [a])
    (b,) = read_womd(tmp_path / "waymo.tfrecord")
    assert b.source == "womd" and a.source == "scenarionet:waymo"
    assert a.summary() | {"source": ""} == b.summary() | {"source": ""}
    for name in ("agent_ids", "agent_types", "x", "y", "heading", "length", "width", "valid", "lights_pos",
                 "lights_state", "lights_raw"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.lane_types == b.lane_types and all(np.array_equal(p, q) for p, q in zip(a.lanes, b.lanes))
    assert a.meta["light_ids"] == b.meta["light_ids"] and a.meta["lane_ids"] == b.meta["lane_ids"]


def test_inspect_command_prints_five_json_lines(real_data, capsys):
    assert main(["inspect", str(real_data), "--json"]) == 0  # the folder's README.md is passed over
    out, err = capsys.readouterr()
    assert err == ""
    rows = [json.loads(line) for line in out.splitlines()]
    assert len(rows) == 5 and {r["id"] for r in rows} >= {"2a1e44d405a6833f", "scene-0103"}
