"""ShardDataModule / ClipStream: windows, skipping + counting, rank/worker splits, seeded order, resume."""

from itertools import islice

import pytest
import torch
from test_training_fixtures import make_box_shards

from vgtraj.errors import InputError, VgtrajError
from vgtraj.shards import iter_clips
from vgtraj.training.datamodule import ClipStream, ShardDataModule, batches_for_worker


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    # 4 shards x 4 clips of 12 frames; every 4th clip has only 2 frames (too short for an 8-frame window)
    return make_box_shards(tmp_path_factory.mktemp("shards"), shards=4, per_shard=4, short_every=4)


def stream(dm: ShardDataModule, **kw) -> ClipStream:
    args = dict(shards=dm.shard_paths, clip_frames=dm.clip_frames, raster=dm.raster, batch_size=dm.batch_size,
                seed=dm.seed, shuffle_buffer=dm.shuffle_buffer)
    return ClipStream(**{**args, **kw})


def test_windows_are_crops_of_long_clips_and_short_ones_are_counted(shards):
    dm = ShardDataModule(str(shards), clip_frames=8, batch_size=2, num_workers=0, shuffle_buffer=4)
    assert dm.raster["height"] == 24 and dm.raster["width"] == 16 and dm.raster["fps"] == 10.0
    full = {c.key: c.frames for c in iter_clips(shards)}
    items = list(islice(iter(stream(dm)), 24))  # two passes over the 12 long clips
    assert {it["key"] for it in items} == {k for k, f in full.items() if len(f) >= 8}
    for it in items:
        video = it["video"]
        assert video.dtype == torch.uint8 and video.shape == (3, 8, 24, 16)
        frames = video.permute(1, 2, 3, 0).numpy()
        clip = full[it["key"]]
        assert any((clip[s:s + 8] == frames).all() for s in range(len(clip) - 7))  # a true window
    assert sum(it["skipped"] for it in items) >= 4  # the 4 short clips of the first pass, counted


def test_batches_are_scaled_to_unit_range_on_the_device(shards):
    dm = ShardDataModule(str(shards), clip_frames=8, batch_size=2, num_workers=0)
    batch = next(iter(dm.train_dataloader()))
    out = dm.on_after_batch_transfer(batch, 0)["video"]
    assert out.dtype == torch.float32 and out.shape == (2, 3, 8, 24, 16)
    assert out.min() >= -1.0 and out.max() <= 1.0 and out.max() == 1.0  # white background -> +1
    assert batch["skipped"].shape == (2,)


def test_ranks_read_disjoint_shards_and_order_is_seeded(shards, monkeypatch):
    dm = ShardDataModule(str(shards), clip_frames=8, batch_size=2, num_workers=0, shuffle_buffer=4)
    keys = {}
    for rank in (0, 1):
        monkeypatch.setenv("RANK", str(rank))
        monkeypatch.setenv("WORLD_SIZE", "2")
        keys[rank] = [it["key"] for it in islice(iter(stream(dm)), 12)]
    shard_of = {r: {k.split("_")[0] for k in ks} for r, ks in keys.items()}
    assert shard_of[0].isdisjoint(shard_of[1]) and len(shard_of[0]) == len(shard_of[1]) == 2
    monkeypatch.setenv("RANK", "0")
    assert [it["key"] for it in islice(iter(stream(dm)), 12)] == keys[0]  # same seed, same order
    other = [it["key"] for it in islice(iter(stream(dm, seed=5)), 12)]
    assert other != keys[0] and sorted(set(other)) == sorted(set(keys[0]))


def test_too_few_shards_for_ranks_is_a_clear_error(shards, monkeypatch):
    dm = ShardDataModule(str(shards), clip_frames=8, batch_size=2, num_workers=0)
    monkeypatch.setenv("RANK", "5")
    monkeypatch.setenv("WORLD_SIZE", "6")
    with pytest.raises(VgtrajError, match="cannot be split"):
        next(iter(stream(dm)))
    assert next(iter(stream(dm, resampled=True)))["video"].shape == (3, 8, 24, 16)


def test_window_longer_than_every_clip_fails_clearly(shards):
    dm = ShardDataModule(str(shards), clip_frames=50, batch_size=2, num_workers=0)
    with pytest.raises(VgtrajError, match="has 50 frames"):
        next(iter(stream(dm)))


def test_bad_shard_paths_name_the_file(tmp_path):
    with pytest.raises(InputError, match="no such shard"):
        ShardDataModule(str(tmp_path / "missing"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no .tar shards"):
        ShardDataModule(str(tmp_path / "empty"))


def test_worker_share_of_consumed_batches():
    assert [batches_for_worker(5, w, 2) for w in (0, 1)] == [3, 2]
    assert batches_for_worker(5, 0, 0) == 5


def test_resume_continues_the_stream_exactly_with_workers(shards):
    """A loader restarted after k batches yields what the uninterrupted loader yields from batch k on."""
    dm = ShardDataModule(str(shards), clip_frames=8, batch_size=2, num_workers=2, shuffle_buffer=4)
    uninterrupted = list(islice(iter(dm.train_dataloader()), 7))
    dm.load_state_dict({"batches_consumed": 3, "seed": dm.seed, "shards": len(dm.shard_paths)})
    resumed = list(islice(iter(dm.train_dataloader()), 4))
    for a, b in zip(uninterrupted[3:], resumed):
        assert a["key"] == b["key"] and torch.equal(a["video"], b["video"])
