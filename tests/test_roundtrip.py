"""The round trip's scoring (synthetic truth, deliberately damaged results) and the targets on real scenes."""

import numpy as np
import pytest

from vgtraj.extract import extract_clip
from vgtraj.extract.synth import Light, moving_box, render
from vgtraj.metrics.roundtrip import RoundTrip, run_roundtrip


@pytest.fixture(scope="module")
def scene():
    t = 40
    boxes = [moving_box("lead", t, 6.0, 0.0, 0.5), moving_box("park", t, 3.0, -3.5, -3.0, color=(200, 60, 200)),
             moving_box("ped", t, -5.0, -2.4, 0.0, 0.4, length=0.7, width=0.7, color=(150, 60, 240), agent_type=1)]
    clip = render(boxes, [Light(-3.0 - 3.0 * np.arange(t) / 10, 3.0, np.full(t, 3, np.int8))], t)
    return clip, extract_clip(clip)


def _score(clip, result, gate=1.0):
    rt = RoundTrip(gate)
    rt.add(clip, result)
    return rt.summary()


def test_clean_synthetic_scene_scores_perfectly(scene):
    s = _score(*scene)
    assert s["clips"] == 1 and s["frames"] == 40 and s["gt_objects"] > 40
    assert s["precision"] == 1.0 and s["recall"] == 1.0 and s["mota"] == 1.0 and s["id_switches"] == 0
    assert s["pos_rmse_m"] < 0.1 and s["speed_rmse_mps"] < 0.3 and s["size_rel_err"] < 0.1
    assert s["light_state_acc"] == 1.0
    ped = s["by_type"]["pedestrian"]
    assert ped["gt_objects"] == 40 and ped["recall"] == 1.0
    assert s["by_type"]["ego"]["recall"] == 1.0 and s["by_type"]["cyclist"]["gt_objects"] == 0


def _damaged(result, keep=None, dx=0.0, ids=None, state=None):
    tracks = {k: v.copy() for k, v in result.tracks.items()}
    lights = {k: v.copy() for k, v in result.lights.items()}
    if ids is not None:
        tracks["track_id"] = ids(tracks)
    tracks["x"] = tracks["x"] + dx * (tracks["category"] == "agent")
    if keep is not None:
        tracks = {k: v[keep(tracks)] for k, v in tracks.items()}
    if state is not None:
        lights["state"] = np.full_like(lights["state"], state)
    return type(result)(result.key, result.num_frames, tracks, lights)


def test_scores_react_to_misses_offsets_switches_and_wrong_states(scene):
    clip, result = scene
    lead = lambda tr: (tr["category"] == "agent") & (np.abs(tr["y"]) < 0.5)  # noqa: E731
    missed = _score(clip, _damaged(result, keep=lambda tr: ~(lead(tr) & (tr["frame"] % 2 == 0))))
    full = _score(clip, result)
    lost = full["gt_objects"] - round(missed["recall"] * missed["gt_objects"])
    tr = clip.truth
    scored_lead = (tr["agent_id"] == "lead") & (tr["agent_visible"] == 1.0)
    assert lost == np.count_nonzero(scored_lead & (tr["agent_frame"] % 2 == 0)) > 10 and missed["precision"] == 1.0 and missed["mota"] < 1.0
    shifted = _score(clip, _damaged(result, dx=0.5))
    assert 0.45 < shifted["pos_rmse_m"] < 0.55 and shifted["recall"] == 1.0
    assert _score(clip, _damaged(result, dx=1.5))["recall"] == 0.0  # beyond the 1-m gate
    swap = lambda tr: np.where(lead(tr) & (tr["frame"] >= 20), 99, tr["track_id"])  # noqa: E731
    switched = _score(clip, _damaged(result, ids=swap))
    assert switched["id_switches"] == 1 and switched["idf1"] < 1.0
    assert _score(clip, _damaged(result, state=1))["light_state_acc"] == 0.0


def test_targets_on_real_scenes(real_data):
    s = run_roundtrip([real_data], "paper", progress=False)
    assert s["clips"] >= 1 and s["gt_objects"] > 0
    assert s["precision"] >= 0.99 and s["recall"] >= 0.98 and s["mota"] >= 0.97
    assert s["id_switches"] <= max(1.0, s["gt_tracks"] / 100)
    assert s["pos_rmse_m"] <= 0.15 and s["speed_rmse_mps"] <= 0.5
    assert s["light_state_acc"] is None or s["light_state_acc"] >= 0.99
    assert set(s["by_type"]) == {"pedestrian", "cyclist", "ego"}
