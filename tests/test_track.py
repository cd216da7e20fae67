"""Tracking: persistent ids through lights, near-colour crossings, the border, and bridged gaps."""

import numpy as np

from vgtraj.extract import extract_clip
from vgtraj.extract.detect import detect_clip
from vgtraj.extract.synth import Box, Light, moving_box, render
from vgtraj.extract.track import TrackConfig, track


def _ids_of(result, xs, ys, frames, tol=0.6):
    """Track id of the agent detected nearest (xs[f], ys[f]) in each frame (-1 if none within tol)."""
    tr = result.tracks
    out = []
    for f in frames:
        rows = np.flatnonzero((tr["frame"] == f) & (tr["category"] == "agent"))
        d = np.hypot(tr["x"][rows] - xs[f], tr["y"][rows] - ys[f])
        out.append(int(tr["track_id"][rows[d.argmin()]]) if len(rows) and d.min() < tol else -1)
    return np.array(out)


def test_vehicle_passing_under_a_light_keeps_its_id():
    t = 40
    car = moving_box("a", t, 9.0, -2.0, -4.0)  # drives under a light at x = 3
    clip = render([car], [Light(3.0, -2.0, np.full(t, 3, np.int8))], t)
    result = extract_clip(clip)
    ids = _ids_of(result, car.x, car.y, range(4, t - 4))
    assert (ids > 0).all() and len(set(ids.tolist())) == 1
    tr = result.tracks
    rows = (tr["track_id"] == ids[0]) & ~tr["touches_border"]
    assert tr["occluded"][rows].sum() >= 8  # frames with the car under the disc...
    err = tr["x"][rows] - car.x[tr["frame"][rows]]
    assert np.abs(err).max() < 0.25  # ...are whole again (fill, then the track's length for a hidden end)
    lights = result.lights
    assert len(lights["frame"]) == t and len(np.unique(lights["track_id"])) == 1
    assert (lights["state"] == 3).all()


def test_near_colour_vehicles_crossing_keep_their_ids():
    t = 20
    # A pulls away ahead of the ego while B, 10 RGB units away in colour, comes the other way in the
    # next lane; they pass each other 0.6 m apart at frame ~8: only their motion tells them apart.
    a = moving_box("a", t, 5.0, 0.0, 3.0, color=(60, 90, 220))
    b = moving_box("b", t, 14.0, 2.4, -8.0, color=(66, 96, 226))
    result = extract_clip(render([a, b], [], t))
    ia = _ids_of(result, a.x, a.y, range(0, 10))  # then A reaches the top border
    ib = _ids_of(result, b.x, b.y, range(6, t), tol=1.0)  # entering: the visible part is off-centre
    assert len(set(ia.tolist())) == 1 and len(set(ib.tolist())) == 1 and ia[0] != ib[0] and ia[0] > 0


def test_objects_entering_and_leaving_at_the_border():
    t = 50
    oncoming = moving_box("on", t, 13.0, 3.0, -7.0)  # enters at the top, leaves at the bottom
    late = Box("late", np.where(np.arange(t) >= 30, 8.0, np.nan), np.full(t, -3.0), np.zeros(t))
    result = extract_clip(render([oncoming, late], [], t))
    tr = result.tracks
    frames = [f for f in range(t) if abs(oncoming.x[f]) < 8.0]  # most of the box inside the window
    ids = _ids_of(result, oncoming.x, oncoming.y, frames)
    assert len(set(ids.tolist())) == 1 and ids[0] > 0
    on_rows = tr["track_id"] == ids[0]
    assert tr["touches_border"][on_rows][0] and tr["touches_border"][on_rows][-1]
    assert not tr["touches_border"][on_rows][len(frames) // 2]
    late_ids = _ids_of(result, late.x, late.y, range(30, t))
    assert len(set(late_ids.tolist())) == 1 and late_ids[0] not in (0, ids[0])


def test_short_gaps_are_bridged_and_long_ones_are_not():
    t = 20
    car = moving_box("a", t, 6.0, 2.5, -2.0)
    det = detect_clip(render([car], [], t).frames)
    keep = ~np.isin(det["frame"], [8, 9]) | (det["category"] == 0)  # the car is missed for two frames
    det = {k: (v[keep] if isinstance(v, np.ndarray) else v) for k, v in det.items()}
    agent = det["category"] == 1
    assert len(np.unique(track(det, TrackConfig(max_gap=3))[agent])) == 1
    assert len(np.unique(track(det, TrackConfig(max_gap=1))[agent])) == 2
    assert (track(det)[det["category"] == 0] == 0).all()  # the ego is always track 0
