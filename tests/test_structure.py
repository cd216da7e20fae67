"""Structural measures: real-looking clips read as traffic; blank, noise and collapsed sets do not."""

import numpy as np
import pytest

from vgtraj.errors import InputError
from vgtraj.extract.synth import traffic_clips
from vgtraj.metrics.structure import KEYS, structural_stats


@pytest.fixture(scope="module")
def real():
    clips = traffic_clips(6, seed=3, num_frames=20)
    arr = np.stack([c.frames for c in clips])
    return arr, clips[0].meta, structural_stats(arr, clips[0].meta)


def test_real_clips_read_as_traffic(real):
    arr, meta, stats = real
    assert set(stats) == set(KEYS)
    assert stats["ego_present"] > 0.95
    assert stats["agents_per_frame"] > 2  # lead, oncoming, parked cars and a pedestrian in view
    assert 0.05 < stats["lane_share"] < 0.5
    assert stats["lights_per_frame"] > 0.2  # the light leaves the window as the ego drives past
    assert stats["diversity"] is None  # no reference given
    again = structural_stats(arr[::2], meta, reference=stats)
    assert 0.6 < again["diversity"] < 1.5  # a subset of the same set is about as varied


def test_blank_noise_and_collapsed_sets_score_differently(real):
    arr, meta, stats = real
    blank = structural_stats(np.full_like(arr, 255), meta, reference=stats)
    assert blank["ego_present"] == blank["agents_per_frame"] == blank["lane_share"] == 0
    assert blank["diversity"] == 0 and blank["temporal_l1"] == 0
    noise = structural_stats(np.random.default_rng(0).integers(0, 256, arr.shape, dtype=np.uint8), meta,
                             reference=stats)
    assert noise["ego_present"] == 0 and noise["lane_share"] < 0.02
    assert noise["agents_per_frame"] < 0.2 * stats["agents_per_frame"]
    assert noise["unknown_per_frame"] > 10 * max(stats["unknown_per_frame"], 0.1)
    collapsed = structural_stats(np.repeat(arr[:1], len(arr), 0), meta, reference=stats)
    assert collapsed["diversity"] == 0 and collapsed["ego_present"] > 0.95
    assert collapsed["variation_rank"] == 0
    frozen = structural_stats(np.repeat(arr[:, :1], arr.shape[1], 1), meta, reference=stats)
    assert frozen["temporal_l1"] == 0 and stats["temporal_l1"] > 0
    assert frozen["temporal_change"] == 0 and stats["temporal_change"] > 0


def test_standard_errors_are_those_of_the_per_clip_reads(real):
    """agents_per_frame_se / lane_share_se: zero for copies of one clip, the spread of the per-clip reads
    over the square root of the clip count otherwise, and None for a single clip."""
    arr, meta, stats = real
    copies = structural_stats(np.repeat(arr[:1], 4, 0), meta)
    assert copies["agents_per_frame_se"] == 0 and copies["lane_share_se"] == 0
    blank = np.full_like(arr[:1], 255)
    mixed = structural_stats(np.concatenate([arr[:1], blank, arr[:1], blank]), meta)
    one = structural_stats(arr[:1], meta)
    # per-clip agents: a, 0, a, 0 -> mean a/2, sample std a/sqrt(3), standard error a/sqrt(12)
    assert mixed["agents_per_frame"] == pytest.approx(one["agents_per_frame"] / 2)
    assert mixed["agents_per_frame_se"] == pytest.approx(one["agents_per_frame"] / np.sqrt(12))
    assert mixed["lane_share_se"] == pytest.approx(one["lane_share"] / np.sqrt(12))
    assert one["agents_per_frame_se"] is None and one["lane_share_se"] is None
    assert stats["agents_per_frame_se"] > 0


def test_two_layouts_taking_turns_are_diverse_by_l1_but_vary_along_one_direction(real):
    """A set that alternates between two real clips keeps half the real set's clip-to-clip L1, but varies
    along one direction; the real clips, each its own scene, along several."""
    arr, meta, stats = real
    assert stats["variation_rank"] > 3  # six clips: at most 5
    two = structural_stats(arr[np.arange(len(arr)) % 2], meta, reference=stats)
    assert two["diversity"] > 0.4
    assert two["variation_rank"] == pytest.approx(1.0, abs=1e-6)
    assert structural_stats(arr[:1], meta)["variation_rank"] is None  # one clip has no variation to read


def test_a_shimmer_is_not_motion(real):
    """Frozen clips whose every pixel wavers by a few grey levels change as much by L1 as the real ones
    move, but no pixel changes visibly; the real clips' agents do."""
    arr, meta, stats = real
    frozen = np.repeat(arr[:, :1], arr.shape[1], 1).astype(np.int16)
    wobble = np.random.default_rng(0).integers(-8, 9, frozen.shape[:-1])[..., None]
    shimmer = structural_stats(np.clip(frozen + wobble, 0, 255).astype(np.uint8), meta, reference=stats)
    assert shimmer["temporal_l1"] > stats["temporal_l1"]
    assert shimmer["temporal_change"] == 0
    assert stats["temporal_change"] > 0.001


def test_specks_count_as_agents_but_read_far_smaller_than_cars(real):
    """Flat 2x2-pixel specks of an agent colour pass the detector (too small for its shape test), so a
    count alone cannot tell them from cars; their median area can."""
    arr, meta, stats = real
    specks = np.full_like(arr, 255)
    for row in range(10, arr.shape[2] - 10, 24):
        specks[:, :, row:row + 2, 10:12] = (90, 50, 170)
    read = structural_stats(specks, meta)
    assert read["agents_per_frame"] >= 2 and read["agent_area_m2"] < 0.1 * stats["agent_area_m2"]
    assert 4 < stats["agent_area_m2"] < 15  # cars of about 4.5 x 1.9 m, some cut by the edge
    assert structural_stats(np.full_like(arr, 255), meta)["agent_area_m2"] is None


def test_soft_agents_keep_their_patch_size_and_show_their_colour_spread(real):
    """Blurred agents are car-sized patches of varying colour that the detector splits or rejects: the
    patch measures keep their size and show the spread, which the agents' own area cannot."""
    import cv2

    arr, meta, stats = real
    assert stats["agent_patch_color_std"] < 1  # every real agent is one flat colour
    assert abs(stats["agent_patch_m2"] - stats["agent_area_m2"]) < 0.1 * stats["agent_area_m2"]
    soft = np.stack([[cv2.GaussianBlur(frame, (0, 0), 1.5) for frame in clip] for clip in arr])
    read = structural_stats(soft, meta)
    assert read["agent_patch_color_std"] > 10
    assert abs(read["agent_patch_m2"] - stats["agent_patch_m2"]) < 0.15 * stats["agent_patch_m2"]
    assert read["unknown_per_frame"] > 1 > stats["unknown_per_frame"]
    blank = structural_stats(np.full_like(arr, 255), meta)
    assert blank["agent_patch_m2"] is None and blank["agent_patch_color_std"] is None


def test_ego_must_have_the_size_of_a_car(real):
    arr, meta, _ = real
    big = arr.copy()
    h, w = arr.shape[2:4]
    big[:, :, h // 2 - 20:h // 2 + 20, w // 2 - 12:w // 2 + 12] = 0  # an 8 x 4.8 m black square (38 m^2)
    assert structural_stats(big, meta)["ego_present"] == 0


def test_bad_input_is_named():
    with pytest.raises(InputError, match="uint8"):
        structural_stats(np.zeros((2, 3, 8, 8, 3), np.float32))
    with pytest.raises(InputError, match=r"\[N,T,H,W,3\]"):
        structural_stats(np.zeros((2, 3, 8, 8), np.uint8))


def test_a_pale_grey_canvas_scores_lanes_but_no_background(real):
    """The lane-grey share alone is gameable by a canvas that drifted grey; background_share is not."""
    arr, meta, stats = real
    grey = np.full_like(arr, 205)
    fake = structural_stats(grey, meta, reference=stats)
    assert fake["lane_share"] > 0.9 > stats["lane_share"]
    assert fake["background_share"] == 0 and stats["background_share"] > 0.4
