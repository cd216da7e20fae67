"""Rasterizer geometry, drawing order, truth and real scenes."""

import numpy as np
import pytest

from vgtraj.raster.config import load_raster_config
from vgtraj.raster.render import SceneRenderer, render_clip
from vgtraj.scenario import Scenario

CFG = load_raster_config("paper")
GREY, WHITE, BLACK = [200, 200, 200], [255, 255, 255], [0, 0, 0]


def make_scene(seconds=3.0, turn_deg=0.0, speed=8.0, dt=0.1, others=(), lights=(), lanes=True, ego_heading=0.3,
               sid="synthetic", origin=(1000.0, -500.0)):
    """Ego driving an arc of ``turn_deg`` in total; ``others``: (dx, dy, dheading, l, w) in the ego frame at t=0,
    moving with the ego. ``lights``: (dx, dy, state) in the ego frame at t=0."""
    t = int(round(seconds / dt))
    k = np.arange(t)
    heading = ego_heading + np.radians(turn_deg) * k / max(1, t - 1)
    step = speed * dt
    x = origin[0] + np.concatenate([[0], np.cumsum(step * np.cos(heading[:-1]))])
    y = origin[1] + np.concatenate([[0], np.cumsum(step * np.sin(heading[:-1]))])
    xs, ys, hs, ls, ws = [x], [y], [heading], [np.full(t, 4.5)], [np.full(t, 2.0)]
    for dx, dy, dh, length, width in others:
        c, s = np.cos(heading), np.sin(heading)
        xs.append(x + c * dx - s * dy)
        ys.append(y + s * dx + c * dy)
        hs.append(heading + dh)
        ls.append(np.full(t, length))
        ws.append(np.full(t, width))
    n = len(xs)
    c0, s0 = np.cos(ego_heading), np.sin(ego_heading)
    lane_list = []
    if lanes:  # a lane 3 m left of the ego's start, along its initial heading
        d = np.linspace(-60, 200, 200)
        lane_list = [np.stack([x[0] + c0 * d - s0 * 3.0, y[0] + s0 * d + c0 * 3.0], 1)]
    lights_pos = np.array([[x[0] + c0 * dx - s0 * dy, y[0] + s0 * dx + c0 * dy] for dx, dy, _ in lights]).reshape(-1, 2)
    lights_state = np.array([[st] * t for _, _, st in lights], np.int8).reshape(-1, t)
    return Scenario(id=sid, source="test", dt=dt, agent_ids=np.array(["ego"] + [f"a{i}" for i in range(n - 1)]),
                    agent_types=np.zeros(n, np.int8), x=np.array(xs), y=np.array(ys), heading=np.array(hs),
                    length=np.array(ls), width=np.array(ws), valid=np.ones((n, t), bool), ego=0, lanes=lane_list,
                    lights_pos=lights_pos, lights_state=lights_state).validate()


def mask_of(frame, rgb):
    return (frame == np.asarray(rgb, np.uint8)).all(-1)


def centres_inside(px_col, px_row, angle, length_px, width_px, h=96, w=54):
    """Pixels whose centre lies inside a box given in image terms (angle: ccw from +col, rows down)."""
    jj, ii = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    u = np.array([np.cos(angle), -np.sin(angle)])  # heading direction in (col, row)
    v = np.array([np.sin(angle), np.cos(angle)])
    du, dv = (jj - px_col) * u[0] + (ii - px_row) * u[1], (jj - px_col) * v[0] + (ii - px_row) * v[1]
    return (np.abs(du) <= length_px / 2) & (np.abs(dv) <= width_px / 2)


def test_box_lands_on_expected_pixels():
    # 5 m ahead, 2 m to the right, same heading: centre col 27 + 10 = 37, row 48 - 25 = 23; 4x2 m box = 20x10 px
    sc = make_scene(seconds=0.3, others=[(5.0, -2.0, 0.0, 4.0, 2.0)], lanes=False)
    clip = render_clip(sc, CFG, 0, 3)
    m = mask_of(clip.frames[0], clip.meta["agent_colors"]["a0"])
    rows, cols = np.nonzero(m)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (13, 32, 32, 41)
    assert m.sum() == 200


def test_rotated_box_pixels_are_exactly_the_centres_inside():
    sc = make_scene(seconds=0.3, others=[(6.3, 1.7, 0.6, 4.4, 1.9)], lanes=False)
    clip = render_clip(sc, CFG, 0, 1)
    tr = clip.truth
    k = np.flatnonzero(~tr["agent_is_ego"])[0]
    expect = centres_inside(tr["agent_px_col"][k], tr["agent_px_row"][k], tr["agent_px_angle"][k],
                            tr["agent_px_length"][k], tr["agent_px_width"][k])
    got = mask_of(clip.frames[0], clip.meta["agent_colors"]["a0"])
    assert (got == expect).all()
    # ego-frame heading 0.6 rad to the left -> image angle pi/2 + 0.6
    assert tr["agent_px_angle"][k] == pytest.approx(np.pi / 2 + 0.6, abs=1e-5)


def test_ego_black_at_centre_facing_up():
    clip = render_clip(make_scene(seconds=0.5, turn_deg=20), CFG, 0, 5)
    for f in clip.frames:
        ego = mask_of(f, BLACK)
        rows, cols = np.nonzero(ego)
        assert (rows.min(), rows.max()) == (48 - 11, 48 + 10)  # 4.5 m long -> rows [36.75, 59.25)
        assert (cols.min(), cols.max()) == (27 - 5, 27 + 4)  # 2 m wide -> cols [22, 32)
    assert clip.meta["agent_colors"]["ego"] == BLACK


def test_lane_runs_up_the_frame_left_of_ego():
    clip = render_clip(make_scene(seconds=0.3), CFG, 0, 1)
    lane = mask_of(clip.frames[0], GREY)
    # 3 m left -> col 27 - 15 = 12, 1.5 m thick -> cols [8.25, 15.75) -> 8..15, full height
    assert np.unique(np.nonzero(lane)[1]).tolist() == list(range(8, 16))
    assert lane[:, 12].all()


def test_slanted_lane_is_1_5_m_wide_to_under_half_a_pixel():
    sc = make_scene(seconds=0.3, lanes=False)
    c, s = np.cos(sc.heading[0, 0] + 0.5), np.sin(sc.heading[0, 0] + 0.5)  # 0.5 rad off the ego heading
    d = np.linspace(-30, 30, 121)[:, None]
    sc.lanes = [np.hstack([sc.x[0, 0] + d * c, sc.y[0, 0] + 1.0 + d * s]).astype(np.float32)]
    sc.lane_types = ["lane"]
    clip = render_clip(sc, CFG, 0, 1)
    lane = mask_of(clip.frames[0], GREY)
    # distance of every pixel centre from the centre line, in metres (image -> world)
    jj, ii = np.meshgrid(np.arange(54) + 0.5, np.arange(96) + 0.5)
    xe, ye = (48 - ii) / 5, (27 - jj) / 5
    h = sc.heading[0, 0]
    wx, wy = sc.x[0, 0] + np.cos(h) * xe - np.sin(h) * ye, sc.y[0, 0] + np.sin(h) * xe + np.cos(h) * ye
    dist = np.abs(-(wx - sc.x[0, 0]) * s + (wy - sc.y[0, 0] - 1.0) * c)
    free = ~mask_of(clip.frames[0], BLACK)
    # canvas sampling (<= 0.035 m at 2x) plus cv2 line edges (<= 0.05 m): under 0.09 m = 0.45 px
    assert lane[(dist < 0.75 - 0.09) & free].all() and not lane[dist > 0.75 + 0.09].any()


def test_lights_drawn_on_top_of_agents_and_truth_lists_them():
    sc = make_scene(seconds=0.3, others=[(6.0, 0.0, 0.0, 4.0, 2.0)], lights=[(6.0, 0.0, 1), (-6.0, 0.0, 3), (0, 3, 0)])
    clip = render_clip(sc, CFG, 0, 2)
    f = clip.frames[0]
    red = mask_of(f, CFG.palette["red"])
    green = mask_of(f, CFG.palette["green"])
    # disc of radius 5 px at (col 27, row 18): covers the agent's centre pixel
    assert red[18, 27] and red.sum() == 80 and green[78, 27]
    agent = mask_of(f, clip.meta["agent_colors"]["a0"])
    assert agent.any() and not (agent & red).any()
    tr = clip.truth
    assert sorted(tr["light_state"][tr["light_frame"] == 0].tolist()) == [1, 3]  # unknown state: not drawn
    k = np.flatnonzero((tr["light_frame"] == 0) & (tr["light_state"] == 1))[0]
    assert (tr["light_px_col"][k], tr["light_px_row"][k]) == pytest.approx((27.0, 18.0), abs=1e-3)


def test_truth_agrees_with_pixels_and_visible_fraction():
    others = [(8.0, 4.0, 0.4, 4.5, 2.0), (-7.0, -3.5, -0.2, 4.5, 2.0), (9.5, 0.0, 0.0, 4.0, 2.0), (30, 0, 0, 4, 2)]
    clip = render_clip(make_scene(seconds=1.0, others=others, lanes=False, turn_deg=10), CFG, 0, 10)
    tr = clip.truth
    assert "a3" not in set(tr["agent_id"].tolist())  # 30 m ahead: outside the 19.2 m window
    for k in np.flatnonzero(~tr["agent_is_ego"]):
        f = tr["agent_frame"][k]
        box = centres_inside(tr["agent_px_col"][k], tr["agent_px_row"][k], tr["agent_px_angle"][k],
                             tr["agent_px_length"][k], tr["agent_px_width"][k])
        painted = mask_of(clip.frames[f], clip.meta["agent_colors"][tr["agent_id"][k]])
        assert (painted == box).all()
        # box of a2 straddles the top edge: 9.5 m ahead, 2 m long half -> rows -9.5..10.5 -> about half inside
        fine = centres_inside(tr["agent_px_col"][k] * 8, tr["agent_px_row"][k] * 8, tr["agent_px_angle"][k],
                              tr["agent_px_length"][k] * 8, tr["agent_px_width"][k] * 8, h=96 * 8, w=54 * 8)
        total = tr["agent_px_length"][k] * tr["agent_px_width"][k] * 64
        assert tr["agent_visible"][k] == pytest.approx(fine.sum() / total, abs=0.02)
    a2 = tr["agent_visible"][tr["agent_id"] == "a2"]
    assert 0.4 < a2.min() < 0.6


def test_slowly_moving_box_has_no_pixel_jitter():
    # an agent creeping forward 0.04 px per frame relative to the ego: its painted top edge must move monotonically
    t = 60
    sc = make_scene(seconds=t * 0.1, others=[(2.0, 0.0, 0.0, 4.0, 2.0)], lanes=False, speed=0.0)
    sc.x[1] += np.arange(t) * 0.008 * np.cos(sc.heading[0])
    sc.y[1] += np.arange(t) * 0.008 * np.sin(sc.heading[0])
    clip = render_clip(sc, CFG, 0, t)
    colour = clip.meta["agent_colors"]["a0"]
    tops = [np.nonzero(mask_of(f, colour))[0].min() for f in clip.frames]
    assert all(b <= a for a, b in zip(tops, tops[1:]))  # never jumps back
    assert tops[0] - tops[-1] in (2, 3)  # 0.47 m = 2.4 px in total


def test_resamples_other_frame_rates():
    fast = make_scene(seconds=2.0, dt=0.05, others=[(4.0, 1.0, 0.0, 4.0, 2.0)])
    slow = make_scene(seconds=2.0, dt=0.1, others=[(4.0, 1.0, 0.0, 4.0, 2.0)])
    a, b = SceneRenderer(fast, CFG), SceneRenderer(slow, CFG)
    assert a.num_frames == b.num_frames == 20
    ca, cb = a.render(0, 20), b.render(0, 20)
    np.testing.assert_allclose(ca.truth["agent_px_col"], cb.truth["agent_px_col"], atol=1e-3)
    assert ca.meta["fps"] == 10.0


def test_scale_presets_keep_the_metric_window():
    for name, ppm in (("scale_3", 3), ("scale_4", 4), ("scale_5", 5), ("scale_6", 6), ("scale_8", 8)):
        cfg = load_raster_config(name)
        assert cfg.height % 2 == 0 and cfg.width % 2 == 0 and cfg.ppm_along == ppm
        along, across = cfg.window_m
        assert abs(along - 19.2) <= 1 / ppm and abs(across - 10.8) <= 1 / ppm
        clip = render_clip(make_scene(seconds=0.2), cfg, 0, 2)
        assert clip.frames.shape == (2, cfg.height, cfg.width, 3)
        assert mask_of(clip.frames[0], BLACK)[cfg.height // 2, cfg.width // 2]


def test_real_scenes_render_with_lanes_and_agents(real_data):
    from vgtraj.sources import iter_scenarios

    lanes_seen = agents_seen = 0
    for sc in iter_scenarios(sorted(real_data.glob("*.pkl"))):
        clip = SceneRenderer(sc, CFG).render(0, min(CFG.clip_frames, sc.num_frames))
        frames = clip.frames
        assert frames.shape[1:] == (96, 54, 3)
        assert mask_of(frames[:, 48, 27], BLACK).all()  # ego at the centre in every frame
        lanes_seen += mask_of(frames, GREY).any()
        others = clip.truth["agent_id"][~clip.truth["agent_is_ego"]]
        agents_seen += len(others) > 0
        for aid in set(others.tolist()):
            assert mask_of(frames, clip.meta["agent_colors"][aid]).any() or \
                clip.truth["agent_visible"][clip.truth["agent_id"] == aid].max() < 0.2
    assert lanes_seen >= 4 and agents_seen >= 4
