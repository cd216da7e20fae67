"""Hostile shard tars: each is read in a child process and must give one InputError naming the shard
(and the clip, where one is to blame), in bounded memory; clips before the damage are still read."""

from __future__ import annotations

import gzip
import io
import json
import struct
import tarfile
import zipfile
import zlib

import numpy as np
import pytest
from isolated import run_cases

from vgtraj.errors import InputError
from vgtraj.shards import Clip, decode_sample, expand_shards, iter_clips, iter_samples, write_shard


def _clip(i: int, t: int = 4, h: int = 6, w: int = 5) -> Clip:
    frames = np.zeros((t, h, w, 3), np.uint8)
    frames[:, i % h, :, 0] = 200  # a few colours: stored as a paletted PNG like real rasters
    truth = {"agent_frame": np.arange(3, dtype=np.int32), "agent_id": np.array(["a", "b", "c"]),
             "agent_x": np.ones(3, np.float32)}
    return Clip(key=f"clip{i:04d}", frames=frames, meta={"fps": 10, "source": "test"}, truth=truth)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "clips-000000.tar"
    write_shard(path, [_clip(i) for i in range(3)])
    return path


def _members(path) -> list[tuple[str, bytes]]:
    with tarfile.open(path) as tar:
        return [(m.name, tar.extractfile(m).read()) for m in tar if m.isfile()]


def _tar(members, end: bool = True) -> bytes:
    """A tar of ``members``; ``end=False`` cuts it right after the last member (no end-of-archive blocks)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name, data in members:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
        cut = tar.offset
    return buf.getvalue() if end else buf.getvalue()[:cut]


def _edit(good, key: str, ext: str, change) -> bytes:
    """The good shard with member ``key.ext`` replaced by ``change(old bytes)``."""
    return _tar([(n, change(d) if n == f"{key}.{ext}" else d) for n, d in _members(good)])


def _png(width: int, rows: int, body: bytes = b"") -> bytes:
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, rows, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", body) + chunk(b"IEND", b""))


def _npz(**columns) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **columns)
    return buf.getvalue()


def _npz_declaring(size: int) -> bytes:
    """A zip whose one member's header claims ``size`` bytes uncompressed (a zip bomb's declaration)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("agent_x.npy", b"\x93NUMPY")
    data = bytearray(buf.getvalue())
    central = data.rfind(b"PK\x01\x02")
    data[central + 24:central + 28] = struct.pack("<I", size)  # uncompressed size in the central directory
    return bytes(data)


def _meta(good, **changes):
    def change(raw):
        meta = json.loads(raw)
        meta.update(changes)
        return json.dumps(meta).encode()
    return _edit(good, "clip0001", "meta.json", change)


def _flip_idat(data: bytes) -> bytes:
    i = data.index(b"IDAT") + 8
    return data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:]


HOSTILE = {  # name -> (shard bytes from the good shard, expected message regex after "<path>: ")
    "truncated inside a member": (lambda g: g.read_bytes()[:2000], r"shard is truncated or corrupt: unexpected end"),
    "truncated at a member boundary": (lambda g: _tar(_members(g)[:6], end=False),
                                       r"shard is truncated after clip clip0001: it ends without the tar end"),
    "gzip-compressed": (lambda g: gzip.compress(g.read_bytes()), r"shard is gzip-compressed"),
    "not a tar at all": (lambda g: b"hello, not a tar" * 64, r"shard is truncated or corrupt"),
    "corrupt PNG (IDAT byte flipped)": (lambda g: _edit(g, "clip0001", "frames.png", _flip_idat),
                                        r"\[record clip0001\]: clip clip0001 is unreadable"),
    "PNG that is not a PNG": (lambda g: _edit(g, "clip0001", "frames.png", lambda d: b"GIF89a" + d[6:]),
                              r"\[record clip0001\]: clip clip0001 is unreadable: frames are not a PNG"),
    "PNG height disagreeing with meta": (lambda g: _edit(g, "clip0001", "frames.png", lambda d: _png(5, 23)),
                                         r"\[record clip0001\]: .*frames PNG is 5x23, meta says 4 frames of 6x5"),
    "gigapixel PNG matching its meta": (lambda g: _edit(_write(_meta(g, height=60000, width=60000, num_frames=1)),
                                                        "clip0001", "frames.png", lambda d: _png(60000, 60000)),
                                        r"\[record clip0001\]: clip clip0001 meta claims 1 frames of 60000x60000"),
    "non-JSON meta": (lambda g: _edit(g, "clip0001", "meta.json", lambda d: b"{not json"),
                      r"\[record clip0001\]: clip clip0001 has no usable meta"),
    "meta nested 100000 deep": (lambda g: _edit(g, "clip0001", "meta.json", lambda d: b"[" * 100_000 + b"]" * 100_000),
                                r"\[record clip0001\]: clip clip0001 has no usable meta"),
    "meta with a negative height": (lambda g: _meta(g, height=-6), r"\[record clip0001\]: .*no usable meta: height is -6"),
    "truth npz holding an object array": (lambda g: _edit(g, "clip0001", "truth.npz",
                                                          lambda d: _npz(agent_id=np.array([{"x": 1}], object))),
                                          r"\[record clip0001\]: .*truth column 'agent_id' is object"),
    "truth npz holding a 2-D column": (lambda g: _edit(g, "clip0001", "truth.npz", lambda d: _npz(x=np.zeros((2, 2)))),
                                       r"\[record clip0001\]: .*truth column 'x' is float64 \(2, 2\)"),
    "truth npz that is not a zip": (lambda g: _edit(g, "clip0001", "truth.npz", lambda d: b"\x00" * 100),
                                    r"\[record clip0001\]: .*truth.npz is not a zip archive"),
    "truth npz cut short": (lambda g: _edit(g, "clip0001", "truth.npz", lambda d: d[: len(d) // 2]),
                            r"\[record clip0001\]: .*truth.npz is not a zip archive"),
    "truth npz declaring 4 GiB": (lambda g: _edit(g, "clip0001", "truth.npz", lambda d: _npz_declaring(2**32 - 1)),
                                  r"\[record clip0001\]: .*truth.npz declares more than 1024 MiB"),
    "truth column shorter than its header": (lambda g: _edit(g, "clip0001", "truth.npz", _short_column),
                                             r"\[record clip0001\]: .*truth column 'agent_x' declares 12 bytes, holds 8"),
}


def _short_column(data: bytes) -> bytes:
    with np.load(io.BytesIO(data)) as z:
        columns = {k: z[k] for k in z.files}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as out:
        for name, column in columns.items():
            npy = io.BytesIO()
            np.save(npy, column)
            out.writestr(f"{name}.npy", npy.getvalue()[:-4] if name == "agent_x" else npy.getvalue())
    return buf.getvalue()


def _write(data: bytes):
    """Bytes -> a temporary shard path (for edits that chain)."""
    import tempfile

    f = tempfile.NamedTemporaryFile(suffix=".tar", delete=False)
    f.write(data)
    f.close()
    from pathlib import Path

    return Path(f.name)


@pytest.fixture(scope="module")
def outcomes(good, tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    cases, paths = [], {}
    for i, (name, (make, _)) in enumerate(HOSTILE.items()):
        path = folder / f"clips-{i:06d}.tar"
        path.write_bytes(make(good))
        paths[name] = str(path)
        cases.append({"reader": "shard", "path": str(path)})
    return dict(zip(HOSTILE, run_cases(cases))), paths


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_shard_gives_one_named_error(outcomes, name):
    import re

    results, paths = outcomes
    result = results[name]
    assert result["outcome"] == "error", result
    assert result["message"].startswith(paths[name]), result
    assert re.match(HOSTILE[name][1], result["message"][len(paths[name]):].lstrip(": ")), result["message"]
    assert result["rss_growth_mb"] < 300, result


def test_clips_before_the_damage_are_read_and_a_bad_clip_can_be_skipped(good, tmp_path):
    cut = tmp_path / "cut.tar"
    cut.write_bytes(good.read_bytes()[:-10240 - 2048])  # the last clip's members and the end blocks
    seen = []
    with pytest.raises(InputError, match=r"cut.tar: shard is truncated.* after clip clip0001"):
        for clip in iter_clips(cut):
            seen.append(clip.key)
    assert seen == ["clip0000", "clip0001"]
    bad = tmp_path / "bad.tar"
    bad.write_bytes(_edit(good, "clip0001", "frames.png", _flip_idat))
    kept, skipped = [], []
    for sample in iter_samples(str(bad)):  # how extract and info skip one clip and go on with its shard
        try:
            kept.append(decode_sample(sample, str(bad)).key)
        except InputError as exc:
            assert exc.record == "clip0001" and exc.path == str(bad)
            skipped.append(exc.record)
    assert kept == ["clip0000", "clip0002"] and skipped == ["clip0001"]


def test_truth_columns_read_back_exactly(good):
    clips = list(iter_clips(good))
    assert [c.key for c in clips] == ["clip0000", "clip0001", "clip0002"]
    truth = clips[1].truth
    assert truth["agent_id"].tolist() == ["a", "b", "c"] and truth["agent_frame"].dtype == np.int32
    assert truth["agent_x"].flags.writeable
    empty = {**_clip(0).truth, "agent_x": np.zeros(0, np.float32)}
    sample = {"__key__": "k", "meta.json": json.dumps({"num_frames": 1, "height": 2, "width": 2}).encode(),
              "frames.png": _edit_png_ok(), "truth.npz": _npz(**empty)}
    assert decode_sample(sample).truth["agent_x"].shape == (0,)


def test_training_decode_leaves_the_truth_unread_and_keeps_the_frames(good):
    """Training decodes frames only: a clip whose truth.npz is not a zip still trains (its frames are
    sound), while every reader of the truth is told which clip is broken."""
    (sample,) = [s for s in iter_samples(str(good)) if s["__key__"] == "clip0001"]
    sample = {**sample, "truth.npz": b"\x00" * 100}
    clip = decode_sample(sample, with_truth=False)
    assert clip.truth is None and np.array_equal(clip.frames, _clip(1).frames)
    with pytest.raises(InputError, match="truth.npz is not a zip archive"):
        decode_sample(sample)


def _edit_png_ok() -> bytes:
    from vgtraj.shards.codec import encode_frames

    return encode_frames(np.zeros((1, 2, 2, 3), np.uint8))[1]


def test_a_shard_named_like_a_url_is_opened_as_a_file(tmp_path, good, monkeypatch):
    """webdataset runs ``pipe:`` URLs as shell commands: a local file named so must stay a file."""
    marker = tmp_path / "pwned"
    name = "pipe:touch pwned; cat good.tar"
    (tmp_path / name).write_bytes(good.read_bytes())
    (tmp_path / "good.tar").write_bytes(good.read_bytes())
    monkeypatch.chdir(tmp_path)
    found = expand_shards("*.tar")[1]
    assert found == f"./{name}"
    import webdataset as wds

    samples = list(wds.tarfile_to_samples()([{"url": found}]))  # what the training data module does
    assert len(samples) == 3 and not marker.exists()
    assert len(list(iter_clips(found))) == 3 and not marker.exists()
