"""The round trip's scoring (synthetic truth, deliberately damaged results) and the targets on real scenes."""

import numpy as np
import pytest

from vgtraj.extract import extract_clip
from vgtraj.extract.synth import Light, moving_box, render
from vgtraj.metrics.roundtrip import RoundTrip, disc_visible, run_roundtrip, visible_parts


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
    lead_even = (tr["agent_id"] == "lead") & (tr["agent_frame"] % 2 == 0)
    assert lost == np.count_nonzero(lead_even) == 20 and missed["precision"] == 1.0
    assert missed["mota"] == pytest.approx(1 - 20 / full["gt_objects"])
    shifted = _score(clip, _damaged(result, dx=0.5))
    assert 0.45 < shifted["pos_rmse_m"] < 0.55 and shifted["recall"] == 1.0
    assert _score(clip, _damaged(result, dx=1.5))["recall"] == 0.0  # beyond the 1-m gate
    swap = lambda tr: np.where(lead(tr) & (tr["frame"] >= 20), 99, tr["track_id"])  # noqa: E731
    switched = _score(clip, _damaged(result, ids=swap))
    assert switched["id_switches"] == 1 and switched["idf1"] < 1.0
    assert _score(clip, _damaged(result, state=1))["light_state_acc"] == 0.0


def test_visible_part_of_a_cut_box():
    # a 4 x 2 m box centred on the top edge (x = 9.6 m of a 19.2 m window): half of it is visible
    share, cx, cy, ln, wd = visible_parts(np.array([9.6, 0.0]), np.array([0.0, 0.0]), np.array([0.0, 0.0]),
                                          np.array([4.0, 4.0]), np.array([2.0, 2.0]), 9.6, 5.4)
    assert share[0] == pytest.approx(0.5) and cx[0] == pytest.approx(8.6) and cy[0] == pytest.approx(0.0)
    assert ln[0] == pytest.approx(2.0) and wd[0] == pytest.approx(2.0)  # the visible 2 x 2 m square
    assert share[1] == 1.0 and cx[1] == 0.0 and ln[1] == 4.0
    assert disc_visible(np.array([0.0, 27.0]), np.array([48.0, 48.0]), 5.0, 54, 96) == pytest.approx([0.5, 1.0],
                                                                                                    abs=0.02)


@pytest.fixture(scope="module")
def cut_scene():
    t = 30  # a car leaving through the top edge, one entering through the left, a pedestrian inside
    boxes = [moving_box("leave", t, 7.0, 1.5, 3.0), moving_box("enter", t, 0.0, 6.5, 0.0, -1.0, color=(200, 60, 200)),
             moving_box("ped", t, -4.0, -2.0, 0.0, length=0.7, width=0.7, color=(150, 60, 240), agent_type=1)]
    clip = render(boxes, [], t)
    return clip, extract_clip(clip)


def test_cut_boxes_are_scored_against_their_visible_part(cut_scene):
    clip, result = cut_scene
    s = _score(clip, result)
    by = s["by_visibility"]
    assert by["full"]["gt_objects"] > 0 and by["ge_50"]["gt_objects"] > 0 and by["lt_50"]["gt_objects"] > 0
    assert s["precision"] == 1.0 and s["recall"] == 1.0 and s["pos_rmse_m"] < 0.1
    assert 0 < s["scored_fraction"] < 1  # the last frames of the leaving car are under 25 % visible
    assert s["dont_care"]["below_min_visible"] == s["boxes_in_frame"] - s["gt_objects"]
    assert s["below_min_visible"]["gt_objects"] == s["dont_care"]["below_min_visible"] > 0
    # the cut car's relative speed is its own (3 m/s forward), not its visible part's (slower)
    leave = (result.tracks["category"] == "agent") & (result.tracks["y"] > 1) & (result.tracks["x"] > 8)
    assert np.nanmedian(result.tracks["rel_vx"][leave]) == pytest.approx(3.0, abs=0.3)


def test_a_stray_detection_is_a_false_positive_unless_it_sits_on_a_dont_care_box(cut_scene):
    clip, result = cut_scene
    base = _score(clip, result)

    def with_row(x, y, frame=5):
        tracks = {k: np.append(v, v[-1]) for k, v in result.tracks.items()}
        tracks["x"][-1], tracks["y"][-1], tracks["frame"][-1], tracks["track_id"][-1] = x, y, frame, 999
        order = np.argsort(tracks["frame"], kind="stable")
        return type(result)(result.key, result.num_frames, {k: v[order] for k, v in tracks.items()}, result.lights)

    stray = _score(clip, with_row(-7.0, -4.0))  # on empty road
    assert stray["fp"] == base["fp"] + 1 and stray["precision"] < 1.0
    assert stray["mota"] == pytest.approx(base["mota"] - 1 / base["gt_objects"])
    # a detection on the leaving car where under 25 % of it is visible is neither hit nor miss
    tr = clip.truth
    g = tr["agent_id"] == "leave"
    share, cx, cy, *_ = visible_parts(*(tr[f"agent_{k}"][g].astype(float) for k in ("x", "y", "heading", "length",
                                                                                     "width")), 9.6, 5.4)
    k = int(np.flatnonzero((share > 0) & (share < 0.25))[0])
    assert _score(clip, with_row(cx[k], cy[k], int(tr["agent_frame"][g][k])))["fp"] == base["fp"]


def test_mota_and_switches_agree_with_motmetrics_on_the_same_matches(scene):
    import motmetrics as mm

    clip, result = scene
    lead = (result.tracks["category"] == "agent") & (np.abs(result.tracks["y"]) < 0.5)
    swapped = _damaged(result, ids=lambda tr: np.where(lead & (tr["frame"] % 10 == 5), 77, tr["track_id"]),
                       keep=lambda tr: ~(lead & (tr["frame"] == 12)))
    ours = _score(clip, swapped)
    # feed motmetrics exactly our per-frame pairs (every other pair infinitely far)
    rt = RoundTrip()
    rt.add(clip, swapped)
    acc = mm.MOTAccumulator(auto_id=False)
    from vgtraj.metrics.roundtrip import truth_boxes

    gt = truth_boxes(clip.truth, clip.meta, 0.1)
    det = swapped.tracks
    for f in range(clip.num_frames):
        g = np.flatnonzero((gt["frame"] == f) & ~gt["is_ego"])
        d = np.flatnonzero((det["frame"] == f) & (det["category"] != "ego") & (det["category"] != "light"))
        pairs, _ = rt._match(gt, g, det, d)
        dist = np.full((len(g), len(d)), np.nan)
        for gi, di in pairs:
            dist[list(g).index(gi), list(d).index(di)] = 0.01
        acc.update(gt["id"][g].tolist(), det["track_id"][d].tolist(), dist, frameid=f)
    row = mm.metrics.create().compute(acc, metrics=["mota", "num_switches"])
    assert ours["id_switches"] == int(row["num_switches"].iloc[0]) > 0
    assert ours["mota"] == pytest.approx(float(row["mota"].iloc[0]))


def test_targets_on_real_scenes(real_data):
    """Issue 12's targets, every box at least 25 % visible scored (signals added beside the ego paths:
    the recorded ones never enter the window)."""
    s = run_roundtrip([real_data], "paper", progress=False, lights_every_m=15.0)
    assert s["clips"] == 5 and s["gt_objects"] > 800 and s["scored_fraction"] > 0.5
    assert s["precision"] >= 0.97 and s["recall"] >= 0.95 and s["mota"] >= 0.9 and s["pos_rmse_m"] <= 0.2
    assert s["lights_scored"] > 500 and s["light_state_acc"] >= 0.99 and s["light_recall"] >= 0.95
    assert s["ego_speed_samples"] > 500 and s["ego_speed_rmse_mps"] <= 0.5
    for bucket in ("full", "ge_50", "lt_50"):
        b = s["by_visibility"][bucket]
        assert b["gt_objects"] > 50 and b["recall"] >= 0.95 and b["pos_rmse_m"] <= 0.2, bucket
    assert s["by_type"]["vehicle"]["speed_rmse_mps"] <= 0.7 and s["rel_vx_rmse_mps"] <= 1.0
    assert set(s["by_type"]) == {"vehicle", "pedestrian", "cyclist", "ego"}
