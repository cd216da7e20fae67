"""Relative dynamics: exact on polynomials, within tolerance through the whole extraction; ego speed."""

import numpy as np

from vgtraj.extract import extract_clip
from vgtraj.extract.dynamics import ego_motion_from_lights, relative_dynamics
from vgtraj.extract.synth import Light, moving_box, render


def test_constant_acceleration_is_exact_and_gaps_are_bridged():
    t = np.arange(30) / 10
    x = 8.0 - 3.0 * t + 0.5 * 1.5 * t**2
    y = 2.0 + 0.5 * t
    dyn = relative_dynamics(np.arange(30), np.ones(30, int), x, y, 0.1)
    assert np.allclose(dyn["rel_vx"], -3.0 + 1.5 * t, atol=1e-6)
    assert np.allclose(dyn["rel_vy"], 0.5, atol=1e-6)
    assert np.allclose(dyn["rel_ax"], 1.5, atol=1e-6) and np.allclose(dyn["rel_ay"], 0.0, atol=1e-6)
    assert np.allclose(dyn["rel_speed"], np.hypot(-3.0 + 1.5 * t, 0.5), atol=1e-6)
    frames = np.delete(np.arange(30), [12, 13])  # two missed frames, bridged by interpolation
    dyn = relative_dynamics(frames, np.ones(28, int), y[frames], y[frames], 0.1)
    assert np.allclose(dyn["rel_vx"], 0.5, atol=1e-6) and np.allclose(dyn["rel_ax"], 0.0, atol=1e-6)


def test_short_tracks_degrade_gracefully():
    dyn = relative_dynamics([0, 1, 5], [1, 1, 2], [0.0, 0.4, 3.0], [0.0, 0.0, 0.0], 0.1)
    assert np.allclose(dyn["rel_vx"][:2], 4.0) and np.isnan(dyn["rel_vx"][2])  # one sample: no velocity
    assert np.isnan(dyn["rel_ax"]).all()


def _track_of(result, category="agent"):
    tr = result.tracks
    rows = tr["category"] == category
    ids, counts = np.unique(tr["track_id"][rows], return_counts=True)
    return rows & (tr["track_id"] == ids[counts.argmax()]) & ~tr["touches_border"]


def test_constant_velocity_recovered_from_frames():
    car = moving_box("a", 40, 8.0, 3.0, -4.0, 0.3)
    result = extract_clip(render([car], [], 40))
    rows = _track_of(result)
    assert rows.sum() > 20
    tr = result.tracks
    assert np.sqrt(np.mean((tr["rel_vx"][rows] + 4.0) ** 2)) < 0.15
    assert np.sqrt(np.mean((tr["rel_vy"][rows] - 0.3) ** 2)) < 0.15
    assert np.abs(tr["rel_accel"][rows]).mean() < 0.4


def test_constant_acceleration_recovered_from_frames():
    car = moving_box("a", 40, -8.0, -3.0, 1.0, ax=1.5)
    result = extract_clip(render([car], [], 40))
    rows = _track_of(result)
    tr = result.tracks
    t = tr["t"][rows]
    assert np.sqrt(np.mean((tr["rel_vx"][rows] - (1.0 + 1.5 * t)) ** 2)) < 0.15
    assert abs(np.median(tr["rel_ax"][rows]) - 1.5) < 0.15
    assert abs(np.median(tr["rel_accel"][rows]) - 1.5) < 0.15


def test_stopped_ego_at_a_red_light():
    t = 40
    lead = moving_box("lead", t, 5.5, 0.0, 0.0)  # waiting ahead, its front under the light's disc
    clip = render([lead], [Light(8.0, 0.0, np.full(t, 1, np.int8))], t)
    result = extract_clip(clip)
    lights = result.lights
    assert len(lights["frame"]) == t and (lights["state"] == 1).all()
    assert len(np.unique(lights["track_id"])) == 1
    assert np.nanmax(lights["ego_speed"]) < 0.05  # 0 km/h at the red light
    rows = _track_of(result)
    assert rows.sum() == t and result.tracks["occluded"][rows].all()
    assert np.nanmax(result.tracks["rel_speed"][rows]) < 0.05
    assert abs(np.median(result.tracks["x"][rows]) - 5.5) < 0.5  # never seen whole: the hidden metre stays hidden


def test_ego_speed_from_a_passed_green_light():
    t = 40
    s = np.arange(t) / 10
    clip = render([], [Light(9.0 - 6.0 * s, -2.5, np.full(t, 3, np.int8))], t)  # ego at 6 m/s
    lights = extract_clip(clip).lights
    inside = np.abs(lights["x"]) < 8.0
    assert inside.sum() > 20 and (lights["state"] == 3).all()
    assert np.abs(lights["ego_speed"][inside] - 6.0).max() < 0.3


def test_ego_speed_and_yaw_rate_while_turning():
    v, w = 5.0, 0.3
    px, py = np.array([6.0, 4.0, -3.0]), np.array([-2.0, 3.0, 4.0])  # lights in the ego frame
    vx, vy = -v + w * py, -w * px  # a static point seen from a turning ego
    est_v, est_w = ego_motion_from_lights(np.zeros(3, int), px, py, vx, vy, 1)
    assert abs(est_v[0] - v) < 0.05 and abs(est_w[0] - w) < 0.02
    none_v, _ = ego_motion_from_lights(np.zeros(0, int), *(np.zeros(0),) * 4, 2)
    assert np.isnan(none_v).all()
