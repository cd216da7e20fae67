"""Divergences: ≈0 on identical sets, large on disjoint ones, floors that behave, empty features handled."""

import json

import numpy as np
import pytest
from scipy.stats import wasserstein_distance

from vgtraj.errors import InputError
from vgtraj.metrics.divergence import (
    _w1_split,
    compare,
    histogram,
    jsd,
    likelihood,
    load_config,
    summary_table,
)
from vgtraj.metrics.scene_stats import FEATURES, SceneStats


def stats(values_per_clip: dict[str, list[float]], feature="rel_speed", prefix="c") -> SceneStats:
    """A SceneStats with samples only in ``feature`` (other features empty)."""
    keys = [f"{prefix}{k}" for k in values_per_clip]
    values = np.concatenate([np.asarray(v, float) for v in values_per_clip.values()])
    clips = np.concatenate([[k] * len(v) for k, v in zip(keys, values_per_clip.values())]).astype(object)
    samples = {f: np.zeros(0) for f in FEATURES}
    sample_clips = {f: np.zeros(0, dtype=object) for f in FEATURES}
    samples[feature], sample_clips[feature] = values, clips
    return SceneStats(samples, sample_clips, np.array(keys, dtype=object))


def clips_from(rng, n_clips, mean, per_clip=60):
    return {i: rng.normal(mean, 1.5, per_clip).clip(0) for i in range(n_clips)}


@pytest.fixture(scope="module")
def config():
    return dict(load_config(), bootstrap=100)


def test_identical_sets_score_zero_and_disjoint_sets_score_one(config):
    rng = np.random.default_rng(0)
    real = stats(clips_from(rng, 20, 5.0))
    same = compare(real, real, config)["features"]["rel_speed"]
    assert same["jsd"] == pytest.approx(0.0, abs=1e-12) and same["w1"] == pytest.approx(0.0, abs=1e-12)
    far = stats({i: np.full(50, 22.0) for i in range(10)}, prefix="g")
    low = stats({i: np.full(50, 2.0) for i in range(10)})
    f = compare(low, far, config)["features"]["rel_speed"]
    assert f["jsd"] == pytest.approx(1.0)  # base 2: disjoint supports -> 1
    assert f["w1"] == pytest.approx(20.0) and f["ks"] == pytest.approx(1.0)


def test_floor_separates_a_shifted_set_from_a_resample(config):
    rng = np.random.default_rng(1)
    real = stats(clips_from(rng, 30, 6.0))
    fresh = stats(clips_from(rng, 20, 6.0), prefix="g")  # same distribution, new clips
    shifted = stats(clips_from(rng, 20, 9.0), prefix="g")
    a = compare(real, fresh, config)["features"]["rel_speed"]
    b = compare(real, shifted, config)["features"]["rel_speed"]
    assert a["jsd_floor"] == b["jsd_floor"] > 0  # the floor depends on the real set only
    lo, hi = a["jsd_floor_interval"]
    assert lo <= a["jsd_floor"] <= hi
    assert a["above_floor"] is False and b["above_floor"] is True
    assert b["jsd"] > 5 * a["jsd_floor"] and b["w1"] > 5 * b["w1_floor"]
    assert b["jsd_interval"][0] <= b["jsd"] * 1.5 and b["jsd_interval"][1] >= b["jsd"] * 0.5


def test_empty_features_are_null_with_a_reason_and_json_clean(config):
    rng = np.random.default_rng(2)
    result = compare(stats(clips_from(rng, 6, 5.0)), stats(clips_from(rng, 4, 5.0), prefix="g"), config)
    lights = result["features"]["ego_speed_red"]
    assert lights["jsd"] is None and lights["w1"] is None and lights["jsd_floor"] is None
    assert "either side" in lights["reason"]
    assert result["mean_jsd"] == pytest.approx(result["features"]["rel_speed"]["jsd"])
    assert result["features_scored"] == 1
    text = json.dumps(result)
    assert "NaN" not in text and "Infinity" not in text
    table = summary_table(result, config)
    assert all(f"| {name} |" in table for name in FEATURES)


def test_a_feature_the_generator_never_draws_scores_the_worst(config):
    rng = np.random.default_rng(5)
    real = stats(clips_from(rng, 10, 5.0), feature="ego_speed_red")
    real.samples["rel_speed"], real.sample_clips["rel_speed"] = np.full(10, 3.0), real.clips.copy()
    gen = stats({i: [3.0] for i in range(10)}, prefix="g")  # rel_speed matches, lights never drawn
    result = compare(real, gen, config)
    red = result["features"]["ego_speed_red"]
    assert red["jsd"] == 1.0 and red["above_floor"] is True and "no generated samples" in red["reason"]
    assert result["features"]["rel_speed"]["jsd"] == pytest.approx(0.0)
    assert result["mean_jsd"] == pytest.approx(0.5) and result["features_above_floor"] == 1
    drawn = stats({i: v for i, v in clips_from(rng, 10, 5.0).items()}, feature="ego_speed_red", prefix="g")
    drawn.samples["rel_speed"], drawn.sample_clips["rel_speed"] = np.full(10, 3.0), drawn.clips.copy()
    assert compare(real, drawn, config)["mean_jsd"] < result["mean_jsd"]  # drawing lights improves the score


def test_floor_is_taken_at_the_generated_sample_size(config):
    rng = np.random.default_rng(6)
    real = stats(clips_from(rng, 60, 6.0, per_clip=20))
    small = compare(real, stats(clips_from(rng, 4, 6.0, per_clip=20), prefix="g"), config)["features"]["rel_speed"]
    large = compare(real, stats(clips_from(rng, 30, 6.0, per_clip=20), prefix="g"), config)["features"]["rel_speed"]
    assert small["floor_clips"] == [4, 56] and large["floor_clips"] == [30, 30]
    assert small["jsd_floor"] > 2 * large["jsd_floor"]  # fewer clips, noisier histograms, higher floor
    assert small["above_floor"] is False and large["above_floor"] is False


def test_config_hash_changes_with_the_bins(config):
    from vgtraj.metrics.divergence import config_hash

    other = dict(config, features=dict(config["features"], sizes={"lo": 0, "hi": 40, "bins": 60}))
    assert config_hash(config) == config_hash(dict(config)) != config_hash(other)


def test_split_w1_matches_scipy():
    rng = np.random.default_rng(3)
    x = np.sort(rng.normal(size=300))
    masks = rng.random((4, 300)) < 0.4
    ref = [wasserstein_distance(x[m], x[~m]) for m in masks]
    assert _w1_split(x, masks) == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_bins_are_fixed_and_clip_out_of_range_values(config):
    spec = config["features"]["sizes"]  # 0..30 m²
    counts = histogram(np.array([-5.0, 0.1, 29.9, 99.0]), spec)
    assert len(counts) == spec["bins"] and counts.sum() == 4
    assert counts[0] == 2 and counts[-1] == 2
    assert jsd(np.array([1.0, 0.0]), np.array([0.0, 1.0]), base=np.e) == pytest.approx(np.log(2))


def test_config_without_bins_for_a_feature_is_a_named_error(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("features:\n  sizes: {lo: 0, hi: 30, bins: 60}\n")
    with pytest.raises(InputError, match="bad.yaml.*min_center_distance"):
        load_config(path)


def test_likelihood_rewards_the_matching_set(config):
    rng = np.random.default_rng(4)
    real = stats(clips_from(rng, 20, 6.0))
    near = compare(real, stats(clips_from(rng, 20, 6.0), prefix="g"), config)["features"]["rel_speed"]
    far = compare(real, stats(clips_from(rng, 20, 12.0), prefix="g"), config)["features"]["rel_speed"]
    assert 0 < far["likelihood"] < near["likelihood"] <= 1
    spec = {"lo": 0.0, "hi": 2.0, "bins": 2}
    assert likelihood(np.array([0.5, 1.5]), np.array([0.5, 1.5]), spec, pseudocount=0) == pytest.approx(0.5)


def test_floor_never_puts_a_clip_and_its_turn_repeat_on_opposite_sides(config):
    """Oversampled shards repeat turning windows (meta ``split_group`` shared with the original): a copy
    on both sides of a real-vs-real split would make the floor look better than real data allows."""
    from vgtraj.metrics.divergence import _floor_picks

    rng = np.random.default_rng(8)
    base = clips_from(rng, 30, 6.0, per_clip=20)
    real = stats({**base, **{f"dup{i}": base[i] for i in range(10)}})  # c0..c29, and cdup0..cdup9 copying c0..c9
    real.clip_groups = np.array([k.replace("dup", "") for k in real.clips], dtype=object)
    n = len(real.clips)

    def groups_split(pick):
        return sum(bool((pick[:, real.clip_groups == g].any(1) & ~pick[:, real.clip_groups == g].all(1)).any())
                   for g in set(real.clip_groups))

    pick = _floor_picks(real.clip_groups, n, 8, 300, rng)
    assert groups_split(pick) == 0
    assert pick.sum(1).min() >= 7 and pick.sum(1).max() <= 8  # whole groups while they fit in 8 clips
    assert groups_split(_floor_picks(None, n, 8, 300, rng)) > 0  # clip by clip, copies do land on both sides
    result = compare(real, stats(clips_from(rng, 8, 6.0, per_clip=20), prefix="g"), config)["features"]["rel_speed"]
    assert result["jsd_floor"] > 0 and result["floor_clips"][0] in (7, 8) and sum(result["floor_clips"]) == n
    real.clip_groups = np.full(n, "one scene", dtype=object)
    assert "2 split groups" in compare(real, real, config)["features"]["rel_speed"]["reason"]
