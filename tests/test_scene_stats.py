"""Scene statistics on hand-made tracks tables whose answers are known."""

import numpy as np
import pytest

from vgtraj.metrics.scene_stats import FEATURES, box_corners, box_gap, compute_stats

TRACK_COLS = (
    "clip",
    "frame",
    "track_id",
    "category",
    "x",
    "y",
    "heading",
    "length",
    "width",
    "area",
    "touches_border",
    "rel_vx",
    "rel_ax",
)


def tracks(*rows):
    """Rows of (clip, frame, track_id, category, x, y, heading, length, width, area, border, rel_vx, rel_ax)."""
    cols = list(zip(*rows))
    return {name: np.array(values) for name, values in zip(TRACK_COLS, cols)}


def row(
    clip,
    frame,
    tid,
    cat,
    x=0.0,
    y=0.0,
    heading=0.0,
    length=4.0,
    width=2.0,
    area=None,
    border=False,
    speed=np.nan,
    accel=np.nan,
):
    return (
        clip,
        frame,
        tid,
        cat,
        x,
        y,
        heading,
        length,
        width,
        length * width if area is None else area,
        border,
        speed,
        accel,
    )


def lights(*rows):
    """Rows of (clip, frame, track_id, x, y, state, ego_speed)."""
    names = ("clip", "frame", "track_id", "x", "y", "state", "ego_speed")
    return {name: np.array(values) for name, values in zip(names, zip(*rows))}


def test_frame_features_have_the_known_values():
    t = tracks(
        # frame 0: ego + two agents in a row ahead: centres 0, 6, 10 -> min centre distance 4;
        # boxes 4 m long -> gaps 6-2-2 = 2 (ego-a1) and 4-4 = 0 (a1-a2 touch) -> min edge distance 0
        row("c", 0, 0, "ego", length=4.6, width=2.0),
        row("c", 0, 1, "agent", x=6.0, speed=3.0, accel=0.5),
        row("c", 0, 2, "agent", x=10.0, speed=1.0, accel=-1.0),
        row("c", 0, 3, "unknown", x=-5.0, length=np.nan, width=np.nan, area=0.3),
        # frame 1: ego + one agent 3 m to the left (oncoming: negative), boxes 2 m wide -> gap 1 m, centres 3 m
        row("c", 1, 0, "ego", length=4.6, width=2.0),
        row("c", 1, 1, "agent", y=3.0, speed=-2.0, accel=0.0),
    )
    s = compute_stats(t, None, num_frames={"c": 3})
    assert s.samples["density"].tolist() == [3, 2, 0]  # frame 2 has nothing (ego lost)
    assert s.samples["unknown_per_frame"].tolist() == [1, 0, 0]
    # both distances: one sample per frame with at least two road users (the same frames)
    assert s.samples["min_center_distance"] == pytest.approx([4.0, 3.0])
    assert s.samples["min_edge_distance"] == pytest.approx([0.0, 1.0])
    assert sorted(s.samples["rel_speed"]) == [-2.0, 1.0, 3.0]  # signed, along the ego heading
    assert sorted(s.samples["rel_accel"]) == [-1.0, 0.0, 0.5]
    assert s.safety["collision_frames"] == 1 and s.safety["collision_rate"] == pytest.approx(1 / 3)
    assert set(FEATURES) <= set(s.samples) and all(len(s.sample_clips[f]) == len(s.samples[f]) for f in s.samples)


def test_density_counts_identified_objects_and_sizes_include_lights():
    t = tracks(row("c", 0, 0, "ego"), row("c", 0, 1, "agent", x=6.0), row("c", 0, 2, "light", x=3.0, y=4.0,
                                                                             area=3.1))
    s = compute_stats(t, None, num_frames={"c": 2})
    assert s.samples["density"].tolist() == [3, 0]  # ego, agent and light; the empty frame counts as 0
    assert sorted(s.samples["sizes"]) == pytest.approx([3.1, 8.0])
    assert s.samples["min_center_distance"].tolist() == [6.0]  # lights are not road users


def test_a_row_beyond_the_stated_clip_length_is_an_error():
    from vgtraj.errors import InputError

    with pytest.raises(InputError, match="frame 5"):
        compute_stats(tracks(row("c", 5, 0, "ego")), None, num_frames={"c": 3})


def test_sizes_count_agents_and_lights_inside_the_frame_only():
    t = tracks(
        row("c", 0, 0, "ego", length=4.6, width=2.0),  # ego: excluded
        row("c", 0, 1, "agent", x=6.0, length=5.0, width=2.5),  # 12.5 m²
        row("c", 0, 2, "agent", x=9.0, length=3.0, width=2.0, border=True),  # cut by the border: excluded
        row("c", 0, 3, "light", x=4.0, y=4.0, length=2.0, width=2.0, area=3.1),
        row("c", 0, 4, "unknown", x=-4.0, area=0.4),
    )
    s = compute_stats(t)
    assert sorted(s.samples["sizes"]) == pytest.approx([3.1, 12.5])


def test_integer_categories_are_read_like_names():
    named = tracks(row("c", 0, 0, "ego"), row("c", 0, 1, "agent", x=5.0), row("c", 0, 2, "agent", x=-5.0))
    coded = dict(named, category=np.array([0, 1, 1]))
    a, b = compute_stats(named), compute_stats(coded)
    assert a.samples["min_center_distance"].tolist() == b.samples["min_center_distance"].tolist() == [5.0]



def test_box_gap_matches_a_dense_boundary_sampling():
    rng = np.random.default_rng(3)
    n = 25
    x, y = rng.uniform(-6, 6, (2, n)), rng.uniform(-6, 6, (2, n))
    h = rng.uniform(-np.pi, np.pi, (2, n))
    length, width = rng.uniform(1, 5, (2, n)), rng.uniform(0.5, 2, (2, n))
    a = box_corners(x[0], y[0], h[0], length[0], width[0])
    b = box_corners(x[1], y[1], h[1], length[1], width[1])
    gap = box_gap(a, b)

    def boundary(quad, k=150):
        s = np.linspace(0, 1, k, endpoint=False)[:, None]
        return np.concatenate([quad[i] + s * (quad[(i + 1) % 4] - quad[i]) for i in range(4)])

    for p in range(n):
        pa, pb = boundary(a[p]), boundary(b[p])
        brute = np.min(np.linalg.norm(pa[:, None] - pb[None], axis=-1))
        if gap[p] > 0:
            assert gap[p] == pytest.approx(brute, abs=0.04)
        else:  # overlap: the boundaries cross, or one box holds the other's centre
            assert brute < 0.04 or inside(a[p], b[p].mean(0)) or inside(b[p], a[p].mean(0))


def inside(quad, point):
    """Point in a counter-clockwise convex quad."""
    edge, rel = np.roll(quad, -1, 0) - quad, point - quad
    return bool(np.all(edge[:, 0] * rel[:, 1] - edge[:, 1] * rel[:, 0] >= 0))


def test_ego_speed_near_lights_is_one_sample_per_frame():
    lt = lights(
        ("c", 0, 1, 5.0, 3.0, 3, 8.0),
        ("c", 0, 2, 6.0, -3.0, 3, 8.0),  # two near greens, same frame -> 1 sample
        ("c", 1, 1, 30.0, 0.0, 3, 9.0),  # green but 30 m away: not near
        ("c", 2, 3, 4.0, 2.0, 1, 0.0),
        ("c", 3, 3, 4.0, 2.0, 1, np.nan),  # red: 0 m/s, then unknown speed
    )
    s = compute_stats(tracks(row("c", 0, 0, "ego")), lt, num_frames={"c": 4})
    assert s.samples["ego_speed_green"].tolist() == [8.0]
    assert s.samples["ego_speed_red"].tolist() == [0.0]


def _red_light_case(state, agent_x):
    """An agent at y=0 driving forward past a light at x=5, y=1 (in its lane) over two frames."""
    t = tracks(
        row("c", 0, 0, "ego", y=-10.0),
        row("c", 1, 0, "ego", y=-10.0),
        row("c", 0, 7, "agent", x=agent_x[0]),
        row("c", 1, 7, "agent", x=agent_x[1]),
    )
    lt = lights(("c", 0, 1, 5.0, 1.0, state, 0.0), ("c", 1, 1, 5.0, 1.0, state, 0.0))
    return compute_stats(t, lt).safety["red_light_violations"]


def test_red_light_violation_is_a_crossing_on_red():
    assert _red_light_case(1, (4.0, 6.0)) == 1  # crosses the stop point on red
    assert _red_light_case(3, (4.0, 6.0)) == 0  # same motion on green
    assert _red_light_case(1, (3.0, 4.5)) == 0  # stops before it


def test_permanence_counts_births_and_deaths_away_from_the_border():
    rows = [row("c", f, 0, "ego") for f in range(4)]
    rows += [row("c", f, 1, "agent", x=8.0, border=True) for f in range(4)]  # whole clip: not counted
    rows += [row("c", f, 2, "agent", x=-6.0) for f in (1, 2)]  # appears and vanishes mid-frame
    rows += [row("c", f, 3, "agent", x=7.0, border=f == 2) for f in (2, 3)]  # born at the border: fine
    rows += [row("c", f, 4, "agent", x=8.5) for f in (3,)]  # born next to track 1: a split
    p = compute_stats(tracks(*rows), num_frames={"c": 4}).permanence
    assert p["tracks"] == 4
    assert (p["born_away"], p["splits"], p["hallucinated"]) == (2, 1, 1)
    assert (p["died_away"], p["vanished"], p["merges"]) == (1, 1, 0)
    assert p["long_track_share"] == 0  # no track spans LONG_TRACK_FRAMES of a 4-frame clip


def test_long_track_share_counts_the_detections_of_tracks_that_last():
    """An agent seen over the whole clip and a blob seen on and off (a new track each time): the share is
    that of the lasting agent's detections, whatever the per-frame counts say."""
    from vgtraj.metrics.scene_stats import LONG_TRACK_FRAMES

    n = LONG_TRACK_FRAMES + 10
    rows = [row("c", f, 0, "ego") for f in range(n)]
    rows += [row("c", f, 1, "agent", x=8.0) for f in range(n)]  # lasts the whole clip
    flicker = [f for f in range(n) if f % 3]  # seen two frames in three
    rows += [row("c", f, 10 + f // 3, "agent", x=-6.0) for f in flicker]  # a new id each time it comes back
    p = compute_stats(tracks(*rows), num_frames={"c": n}).permanence
    assert p["long_track_share"] == n / (n + len(flicker))


def test_empty_tables_give_empty_features_not_errors():
    s = compute_stats({}, {}, num_frames={"c": 5})
    assert s.samples["density"].tolist() == [0] * 5
    assert len(s.samples["sizes"]) == 0 and s.safety["red_light_violations"] == 0
    assert s.permanence["born_away_rate"] is None
