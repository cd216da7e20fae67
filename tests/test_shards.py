import numpy as np
import pytest

from vgtraj.errors import InputError
from vgtraj.shards import Clip, expand_shards, iter_clips, write_shard


def _clip(i, t=7, h=12, w=9, truth=True):
    rng = np.random.default_rng(i)
    frames = rng.integers(0, 256, (t, h, w, 3), dtype=np.uint8)
    tr = {"agent_frame": np.arange(3, dtype=np.int32), "agent_id": np.array(["a", "b", "c"])} if truth else None
    return Clip(key=f"clip{i:04d}", frames=frames, meta={"fps": 10, "source": "test"}, truth=tr)


def test_round_trip_is_lossless(tmp_path):
    clips = [_clip(i) for i in range(3)] + [_clip(9, t=3, truth=False)]
    assert write_shard(tmp_path / "clips-000000.tar", clips) == 4
    back = list(iter_clips(tmp_path))
    assert [c.key for c in back] == [c.key for c in clips]
    for a, b in zip(clips, back):
        np.testing.assert_array_equal(a.frames, b.frames)
        assert b.meta["num_frames"] == a.num_frames and b.meta["height"] == a.height
        if a.truth is None:
            assert b.truth is None
        else:
            assert b.truth["agent_id"].tolist() == ["a", "b", "c"]
    assert not list(tmp_path.glob("*.tmp"))


def test_partial_write_leaves_no_shard(tmp_path):
    def broken():
        yield _clip(0)
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        write_shard(tmp_path / "clips-000000.tar", broken())
    assert not (tmp_path / "clips-000000.tar").exists()
    with pytest.raises(InputError, match="no .tar shards"):
        expand_shards(tmp_path)


def test_truncated_shard_names_file(tmp_path):
    path = tmp_path / "clips-000000.tar"
    write_shard(path, [_clip(i) for i in range(3)])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="clips-000000.tar"):
        list(iter_clips(path))


def test_meta_only_iteration_and_bad_meta_is_named(tmp_path):
    from vgtraj.shards import iter_samples
    from vgtraj.shards.reader import sample_meta

    path = tmp_path / "clips-000000.tar"
    write_shard(path, [_clip(0, t=4)])
    (clip,) = iter_clips(path, with_frames=False)
    assert clip.meta["num_frames"] == 4 and clip.frames.shape == (4, 0, 0, 3) and clip.truth is None
    sample = next(iter_samples(str(path)))
    sample["meta.json"] = b'{"num_frames": 4}'
    with pytest.raises(InputError, match=r"clips-000000.tar.*clip clip0000 has no usable meta.*height"):
        sample_meta(sample)


def test_truth_npz_stores_small_columns_deflates_large_and_reads_back_exactly():
    import io
    import zipfile

    from vgtraj.shards.writer import STORE_BELOW, npz_bytes

    columns = {"light_x": np.zeros(0, np.float32), "agent_type": np.arange(8, dtype=np.int8),
               "agent_x": np.linspace(0, 1, 600, dtype=np.float32), "agent_id": np.array(["veh_1"] * 300)}
    data = npz_bytes(columns)
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        kinds = {info.filename: info.compress_type for info in zf.infolist()}
    for name, value in columns.items():
        expected = zipfile.ZIP_STORED if value.nbytes < STORE_BELOW else zipfile.ZIP_DEFLATED
        assert kinds[f"{name}.npy"] == expected
    loaded = np.load(io.BytesIO(data), allow_pickle=False)
    for name, value in columns.items():
        assert loaded[name].dtype == value.dtype and np.array_equal(loaded[name], value)


def test_truth_npz_is_a_valid_deterministic_zip_for_any_layout_and_refuses_objects():
    import io
    import zipfile

    from vgtraj.shards.writer import npz_bytes

    grid = np.arange(12, dtype=np.float64).reshape(3, 4)
    columns = {"fortran": np.asfortranarray(grid), "strided": grid[:, ::2], "big_endian": grid.astype(">f4"),
               "scalar": np.float32(2.5), "über": np.ones(100, np.int16), "flags": np.array([True, False] * 200)}
    data = npz_bytes(columns)
    assert npz_bytes(columns) == data  # no timestamps: the same truth gives the same bytes
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        assert zf.testzip() is None  # every member's CRC-32 and size check out
        assert sorted(zf.namelist()) == sorted(f"{k}.npy" for k in columns)
    loaded = np.load(io.BytesIO(data), allow_pickle=False)
    for name, value in columns.items():
        value = np.asarray(value)
        assert loaded[name].dtype == value.dtype and loaded[name].shape == value.shape
        assert np.array_equal(loaded[name], value)
    with pytest.raises(ValueError, match="agent_id.*objects"):
        npz_bytes({"agent_id": np.array(["a", None], dtype=object)})
