"""The Scenario contract's validation: each broken field gives a named error."""

import numpy as np
import pytest

from vgtraj.scenario import Scenario, ScenarioError


def make(n=3, t=5, **over):
    rng = np.random.default_rng(0)
    fields = dict(
        id="abc",
        source="test",
        dt=0.1,
        agent_ids=[f"a{i}" for i in range(n)],
        agent_types=np.zeros(n, np.int8),
        x=rng.normal(size=(n, t)),
        y=rng.normal(size=(n, t)),
        heading=np.zeros((n, t)),
        length=np.full((n, t), 4.5),
        width=np.full((n, t), 1.9),
        valid=np.ones((n, t), bool),
        ego=0,
        lanes=[np.array([[0, 0], [10, 0]])],
        lights_pos=np.array([[5.0, 1.0]]),
        lights_state=np.ones((1, t), np.int8),
    )
    fields.update(over)
    return Scenario(**fields)


def test_valid_scenario_normalises_dtypes():
    s = make().validate("f.pkl")
    assert s.x.dtype == np.float32 and s.valid.dtype == bool
    assert s.lights_state.dtype == np.int8 and s.lane_types == ["lane"]
    assert s.summary() == {
        "id": "abc", "source": "test", "num_frames": 5, "dt": 0.1, "num_agents": 3,
        "num_lanes": 1, "num_traffic_lights": 1, "ego_id": "a0",
    }


def test_invalid_states_are_zeroed_not_rejected():
    x = np.zeros((3, 5))
    x[1, 2] = np.nan
    valid = np.ones((3, 5), bool)
    valid[1, 2] = False
    s = make(x=x, valid=valid).validate()
    assert s.x[1, 2] == 0


@pytest.mark.parametrize(
    "over, field, words",
    [
        ({"x": np.full((3, 5), np.nan)}, "x", "NaN"),
        ({"heading": np.full((3, 5), np.inf)}, "heading", "non-finite"),
        ({"length": np.zeros((3, 5))}, "length", "non-positive"),
        ({"width": np.full((3, 4), 2.0)}, "width", "length mismatch"),
        ({"ego": 7}, "ego", "outside"),
        ({"ego": None}, "ego", "missing"),
        ({"valid": np.array([[False] * 5, [True] * 5, [True] * 5])}, "ego", "never valid"),
        ({"dt": 0.0}, "dt", "positive"),
        ({"lights_state": np.ones((1, 4), np.int8)}, "lights_state", "shape"),
    ],
)
def test_named_errors(over, field, words):
    with pytest.raises(ScenarioError) as info:
        make(**over).validate("data/x.tfrecord", record=4)
    err = info.value
    assert err.field == field and words in str(err)
    assert str(err).startswith("data/x.tfrecord [record 4]: scenario abc")


def test_non_finite_lane_point_names_the_lane():
    lanes = [np.array([[0, 0], [10, 0]]), np.array([[0, 3.5], [np.inf, 3.5]]), np.array([[0, 7.0], [5, 7]])]
    with pytest.raises(ScenarioError, match=r"field lanes: lane 1 has non-finite points"):
        make(lanes=lanes).validate("f.pkl")
    assert len(make(lanes=[lanes[0], lanes[2]]).validate("f.pkl").lanes) == 2
    assert make(lanes=[]).validate("f.pkl").lanes == []
