"""Detection on synthetic frames drawn by the clip contract: geometry, lights, colours, robustness."""

import numpy as np
import pytest

from vgtraj.errors import InputError
from vgtraj.extract import extract_clip
from vgtraj.extract.detect import AGENT, EGO, LIGHT, UNKNOWN, detect_clip
from vgtraj.extract.synth import Box, Light, moving_box, render
from vgtraj.shards import Clip


def _rows(det, frame, category):
    return np.flatnonzero((det["frame"] == frame) & (det["category"] == category))


def test_box_geometry_is_recovered_in_ego_metres():
    box = Box("a", np.array([6.3]), np.array([2.4]), np.array([np.radians(30)]), 4.5, 1.9, (60, 90, 220))
    clip = render([box], [], 1)
    det = detect_clip(clip.frames, clip.meta)
    (i,) = _rows(det, 0, AGENT)
    assert abs(det["x"][i] - 6.3) < 0.1 and abs(det["y"][i] - 2.4) < 0.1
    assert abs(det["length"][i] - 4.5) < 0.3 and abs(det["width"][i] - 1.9) < 0.3
    assert abs(np.degrees(det["heading"][i]) - 30) < 3
    assert tuple(det["color"][i]) == (60, 90, 220)
    assert det["rectangularity"][i] > 0.85 and not det["touches_border"][i]
    (e,) = _rows(det, 0, EGO)
    assert np.hypot(det["x"][e], det["y"][e]) < 0.15


def test_vehicle_under_a_light_is_still_found_whole():
    box = Box("a", np.array([5.0]), np.array([-2.0]), np.array([0.0]), 4.5, 1.9, (70, 80, 230))
    clip = render([box], [Light(5.5, -2.0, np.array([1]))], 1)
    det = detect_clip(clip.frames, clip.meta)
    (li,) = _rows(det, 0, LIGHT)
    assert det["light_state"][li] == 1 and abs(det["x"][li] - 5.5) < 0.15
    (i,) = _rows(det, 0, AGENT)
    assert abs(det["x"][i] - 5.0) < 0.2 and abs(det["y"][i] + 2.0) < 0.15
    assert abs(det["area"][i] - 4.5 * 1.9) < 1.2  # the disc's pixels were given back to the vehicle


def test_touching_agents_of_different_colours_are_separated():
    a = Box("a", np.array([6.0]), np.array([1.0]), np.array([0.0]), 4.5, 2.0, (60, 90, 220))
    b = Box("b", np.array([6.0]), np.array([-1.0]), np.array([0.0]), 4.5, 2.0, (200, 60, 200))
    clip = render([a, b], [], 1)
    det = detect_clip(clip.frames, clip.meta)
    rows = _rows(det, 0, AGENT)
    assert len(rows) == 2
    assert sorted(np.round(det["y"][rows]).tolist()) == [-1.0, 1.0]
    clip.meta["agent_colors"] = {"a": [0, 0, 0], "b": [0, 0, 0]}  # a wrong hint changes nothing: never read
    det_hint = detect_clip(clip.frames, clip.meta)
    assert all(np.array_equal(det_hint[k], det[k]) for k in ("x", "y", "category"))
    queue = [Box(f"q{k}", np.array([4.5 * k - 4.5]), np.array([-2.5]), np.array([0.0]), 4.5, 1.9, c)
             for k, c in enumerate([(60, 90, 220), (200, 60, 200), (60, 200, 230)])]  # bumper to bumper
    det = detect_clip(render(queue, [], 1).frames)  # no colour list: k-means picks 3 clusters
    rows = _rows(det, 0, AGENT)
    assert len(rows) == 3 and np.allclose(np.sort(det["x"][rows]), [-4.5, 0.0, 4.5], atol=0.2)


def test_agent_touching_the_ego_is_split_from_it():
    side = Box("side", np.array([0.5]), np.array([1.9]), np.array([0.0]), 4.5, 1.9, (60, 200, 230))  # flush
    clip = render([side], [], 1)
    for meta in (clip.meta, {}):  # with and without the clip's colour list
        det = detect_clip(clip.frames, meta)
        (e,) = _rows(det, 0, EGO)
        (i,) = _rows(det, 0, AGENT)
        assert abs(det["y"][e]) < 0.15 and abs(det["y"][i] - 1.9) < 0.15 and abs(det["x"][i] - 0.5) < 0.15


def test_palette_is_read_from_meta():
    palette = {"red": [0, 200, 0], "green": [255, 0, 0]}  # swapped on purpose
    clip = render([], [Light(5.0, 0.0, np.array([1]))], 1, palette=palette)  # drawn "red" = (0, 200, 0)
    det = detect_clip(clip.frames, clip.meta)
    assert det["light_state"][_rows(det, 0, LIGHT)].tolist() == [1]
    det = detect_clip(clip.frames, {})  # paper defaults: the same pixels read as green
    assert det["light_state"][_rows(det, 0, LIGHT)].tolist() == [3]


def test_boxes_cut_by_the_border_are_flagged():
    box = moving_box("a", 1, 9.0, 0.0, 0.0)  # front beyond the top edge (window is +-9.6 m)
    det = detect_clip(render([box], [], 1).frames)
    (i,) = _rows(det, 0, AGENT)
    assert det["touches_border"][i]


def test_noise_black_white_frames_do_not_crash():
    rng = np.random.default_rng(0)
    noise = extract_clip(Clip("noise", rng.integers(0, 256, (4, 96, 54, 3), dtype=np.uint8), {})).counts()
    assert noise["ego"] == 0 and noise["light"] == 0
    assert noise["agent"] <= 0.02 * noise["detections"]  # noise is (almost all) unknown, and counted
    assert noise["unknown"] > 0 and noise["noise_blobs"] > 0
    black = extract_clip(Clip("black", np.zeros((2, 96, 54, 3), np.uint8), {})).counts()
    assert black["ego"] == 0 and black["unknown"] == 2  # one frame-sized dark blob is not an ego
    white = extract_clip(Clip("white", np.full((2, 96, 54, 3), 255, np.uint8), {})).counts()
    assert white["detections"] == 0


def test_wrong_shapes_raise_and_float_frames_are_converted():
    for bad in (np.zeros((3, 96, 54), np.uint8), np.zeros((96,), np.uint8), np.zeros((2, 96, 54, 2), np.uint8)):
        with pytest.raises(InputError, match="frames must be RGB"):
            detect_clip(bad, where="clip x")
    with pytest.raises(InputError, match="meta says 96x54"):
        detect_clip(np.zeros((1, 48, 27, 3), np.uint8), {"height": 96, "width": 54})
    with pytest.raises(InputError, match="NaN"):
        detect_clip(np.full((1, 8, 8, 3), np.nan))
    clip = render([moving_box("a", 2, 6.0, 2.5, 0.0)], [], 2)
    as_uint8 = detect_clip(clip.frames, clip.meta)
    as_float = detect_clip(clip.frames / 255.0, clip.meta)
    assert np.allclose(as_uint8["x"], as_float["x"]) and (as_uint8["category"] == as_float["category"]).all()
    assert UNKNOWN not in as_uint8["category"]


def test_signal_coloured_specks_removed_by_opening_give_no_light():
    """Generated frames have stray signal-hued pixels; when the opening removes them all, no crash."""
    frames = np.full((3, 96, 54, 3), 255, np.uint8)
    frames[1, 40, 20] = (230, 30, 30)  # one red pixel: signal hue, far too small to survive opening
    frames[2, 10, 5] = (40, 200, 40)
    counts = extract_clip(Clip("specks", frames, {})).counts()
    assert counts["light"] == 0 and counts["ego"] == 0


def test_a_box_cut_to_a_thin_strip_by_a_side_edge_survives_the_opening():
    # a car 2 m wide whose centre is 6.2 m to the left: one column of it is inside the 10.8-m window
    car = Box("c", np.array([3.0]), np.array([6.2]), np.array([0.0]), 4.5, 2.0, (60, 90, 220))
    frames = render([car], [], 1).frames
    assert (frames[0, :, :2] != 255).any(2).sum(0).tolist() == [22, 0]
    det = detect_clip(frames)
    rows = [r for r in range(len(det["frame"])) if det["category"][r] != EGO]
    assert len(rows) == 1 and det["touches_border"][rows[0]]
    assert det["x"][rows[0]] == pytest.approx(3.0, abs=0.3) and det["y"][rows[0]] > 5.0
