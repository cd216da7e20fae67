"""Reading shards: path expansion, sample decoding, and a plain iterator over clips.

Shards come from other machines too, so every sample is checked before anything is allocated for it:
tar members are grouped by webdataset's own ``tar_file_expander`` + ``group_by_keys`` (what
``tarfile_to_samples`` does in training, without its URL opener: a local name like ``pipe:...`` is never
run); only plain tar is read (compression could inflate a member far past the file's size); the PNG
header's size must agree with the meta before the PNG is decoded, and the clip is at most
:data:`MAX_CLIP_BYTES` decoded; truth must be an npz of 1-D numeric or string columns whose declared
sizes match their bytes. Training builds its own WebDataset pipeline and reuses :func:`decode_sample`.
"""

from __future__ import annotations

import glob
import io
import json
import os
import struct
import tarfile
import zipfile
import zlib
from collections.abc import Iterable, Iterator

import numpy as np
from braceexpand import braceexpand

from vgtraj.errors import InputError
from vgtraj.shards.clip import Clip
from vgtraj.shards.codec import decode_frames

MAX_CLIP_BYTES = 2 << 30  # decoded RGB frames of one clip (a 200-s, 10-fps clip of 256x256 is 0.4 GB)
MAX_TRUTH_BYTES = 1 << 30  # decoded truth columns of one clip
_COMPRESSED = {b"\x1f\x8b": "gzip", b"BZh": "bzip2", b"\xfd7zXZ": "xz", b"\x28\xb5\x2f\xfd": "zstd"}
_PNG = b"\x89PNG\r\n\x1a\n"


def expand_shards(specs: str | os.PathLike | Iterable[str | os.PathLike]) -> list[str]:
    """Folders (their ``*.tar``), globs, brace patterns (``clips-{000..009}.tar``) or files -> sorted paths."""
    if isinstance(specs, (str, os.PathLike)):
        specs = [specs]
    out: list[str] = []
    for spec in specs:
        spec = str(spec)
        if os.path.isdir(spec):
            found = sorted(glob.glob(os.path.join(spec, "*.tar")))
        elif "{" in spec:
            found = [p for p in braceexpand(spec) if os.path.exists(p)]
        elif any(ch in spec for ch in "*?["):
            found = sorted(glob.glob(spec))
        elif os.path.isfile(spec):
            found = [spec]
        else:
            raise InputError(spec, "no such shard file or folder")
        if not found:
            raise InputError(spec, "contains no .tar shards")
        out.extend(found)
    # webdataset opens "pipe:cmd" / "scheme://" names as commands or URLs: keep local files local
    return [p if os.path.isabs(p) or ":" not in p.split(os.sep)[0] else os.path.join(".", p) for p in out]


def sample_meta(sample: dict, source: str = "<shard>") -> dict:
    """A raw sample's meta, with the sizes every reader needs (num_frames, height, width) as ints.

    Raises InputError naming the shard and the clip, so callers that skip bad clips can count them.
    """
    key = sample.get("__key__", "?")
    where = sample.get("__url__", source)
    try:
        meta = json.loads(sample["meta.json"])
        for name in ("num_frames", "height", "width"):
            meta[name] = int(meta[name])
            if meta[name] <= 0:
                raise ValueError(f"{name} is {meta[name]}")
    except (KeyError, ValueError, TypeError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise InputError(where, f"clip {key} has no usable meta: {_brief(exc)}", record=key) from None
    if meta["num_frames"] * meta["height"] * meta["width"] * 3 > MAX_CLIP_BYTES:
        raise InputError(where, f"clip {key} meta claims {meta['num_frames']} frames of {meta['height']}x"
                         f"{meta['width']}, more than {MAX_CLIP_BYTES >> 20} MiB decoded", record=key)
    return meta


def decode_sample(sample: dict, source: str = "<shard>", with_truth: bool = True) -> Clip:
    """A raw WebDataset sample (bytes per key) -> Clip; raises InputError naming shard and key.
    ``with_truth=False`` leaves ``truth.npz`` unread (``Clip.truth`` None): training needs only the
    frames, and checking and parsing the truth was more than half of this function's time on the
    demo's clips (docs/learning.md, session 25)."""
    key = sample.get("__key__", "?")
    where = sample.get("__url__", source)
    meta = sample_meta(sample, source)
    try:
        frame_keys = [k for k in sample if k.startswith("frames.")]
        if len(frame_keys) != 1:
            raise ValueError(f"expected one frames.* entry, found {frame_keys}")
        data = sample[frame_keys[0]]
        _check_png_size(data, meta)
        frames = decode_frames(frame_keys[0], data, meta["height"], meta["num_frames"])
        truth = _load_truth(sample["truth.npz"]) if with_truth and "truth.npz" in sample else None
    except (KeyError, ValueError, OSError) as exc:
        raise InputError(where, f"clip {key} is unreadable: {_brief(exc)}", record=key) from None
    return Clip(key=key, frames=frames, meta=meta, truth=truth)


def _check_png_size(data: bytes, meta: dict) -> None:
    """The PNG's IHDR size must be what the meta says, read before the PNG is decoded (a small PNG can
    declare a gigapixel image)."""
    if not data.startswith(_PNG) or data[12:16] != b"IHDR" or len(data) < 24:
        raise ValueError("frames are not a PNG (no PNG signature and IHDR header)")
    width, rows = struct.unpack(">II", data[16:24])
    if (width, rows) != (meta["width"], meta["height"] * meta["num_frames"]):
        raise ValueError(f"frames PNG is {width}x{rows}, meta says {meta['num_frames']} frames of "
                         f"{meta['height']}x{meta['width']} ({meta['width']}x{meta['height'] * meta['num_frames']})")


def _load_truth(data: bytes) -> dict[str, np.ndarray]:
    """truth.npz -> columns, checked before numpy reads them: a zip of .npy members whose headers
    declare 1-D bool/int/float/string arrays of exactly the member's size, in bounded total."""
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
        members = archive.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError) as exc:
        raise ValueError(f"truth.npz is not a zip archive ({exc})") from None
    if sum(m.file_size for m in members) > MAX_TRUTH_BYTES:
        raise ValueError(f"truth.npz declares more than {MAX_TRUTH_BYTES >> 20} MiB of columns")
    truth = {}
    try:
        for member in members:
            if not member.filename.endswith(".npy"):
                raise ValueError(f"truth.npz holds {member.filename!r}, not an .npy column")
            with archive.open(member) as f:
                version = np.lib.format.read_magic(f)
                header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                          else np.lib.format.read_array_header_2_0)(f)
                shape, fortran, dtype = header
                if len(shape) != 1 or dtype.kind not in "biufSU" or dtype.fields is not None:
                    raise ValueError(f"truth column {member.filename[:-4]!r} is {dtype} {shape}, not a 1-D "
                                     "numeric or string column")
                expected = shape[0] * dtype.itemsize
                if member.file_size - f.tell() != expected:
                    raise ValueError(f"truth column {member.filename[:-4]!r} declares {expected} bytes, "
                                     f"holds {member.file_size - f.tell()}")
                raw = f.read(expected + 1)
                if len(raw) != expected:
                    raise ValueError(f"truth column {member.filename[:-4]!r} holds {len(raw)} bytes, not {expected}")
                truth[member.filename[:-4]] = np.frombuffer(raw, dtype, shape[0]).copy()
    except (zipfile.BadZipFile, EOFError, zlib.error, RuntimeError) as exc:  # truncated / corrupt members
        raise ValueError(f"truth.npz is corrupt ({type(exc).__name__}: {exc})") from None
    return truth


def _brief(exc: Exception) -> str:
    text = str(exc)
    return text if len(text) <= 300 else text[:297] + "..."


def iter_clips(specs, with_frames: bool = True) -> Iterator[Clip]:
    """Every clip in the shards, in order. ``with_frames=False`` decodes meta only (no frames, no truth)."""
    for path in expand_shards(specs):
        for sample in iter_samples(path):
            if with_frames:
                yield decode_sample(sample, path)
                continue
            meta = sample_meta(sample, path)
            empty = np.zeros((meta["num_frames"], 0, 0, 3), np.uint8)
            yield Clip(key=sample["__key__"], frames=empty, meta=meta, truth=None)


def iter_samples(path: str) -> Iterator[dict]:
    """Raw samples (bytes per key) of one plain-tar shard, grouped as webdataset groups them.

    A truncated or corrupt tar raises InputError naming the shard and the last clip read before the
    damage (those before it were yielded). Callers that want to skip one bad clip and keep reading
    its shard decode these themselves (:func:`decode_sample`)."""
    from webdataset import tariterators  # imports torch: keep it off the CLI's start-up path

    def reraise(exc):
        raise exc

    last = None
    try:
        with open(path, "rb") as stream:
            head = stream.read(6)
            kind = next((name for magic, name in _COMPRESSED.items() if head.startswith(magic)), None)
            if kind is not None:
                raise InputError(path, f"shard is {kind}-compressed: vgtraj reads plain tar (decompress it first)")
            if not head:
                raise InputError(path, "not a tar shard: empty file")
            stream.seek(0)
            files = tariterators.tar_file_expander([{"url": path, "stream": stream}], handler=reraise)
            for sample in tariterators.group_by_keys(files, handler=reraise):
                last = sample["__key__"]
                yield sample
            _check_end_of_archive(stream, path, last)
    except (tarfile.TarError, ValueError, EOFError, OSError, zlib.error) as exc:
        problem = str(exc.args[0] if exc.args else exc).split(" @ ")[0]  # webdataset appends " @ <stream>"
        after = f" after clip {last}" if last is not None else ""
        raise InputError(path, f"shard is truncated or corrupt{after}: {problem}") from None


def _check_end_of_archive(stream, path: str, last) -> None:
    """A tar ends with two zero blocks; a shard cut at a member boundary reads as a shorter valid tar
    without this check (every vgtraj member ends in non-zero bytes: PNG IEND, JSON, zip directory)."""
    stream.seek(0, os.SEEK_END)
    size = stream.tell()
    stream.seek(max(0, size - 1024))
    if size % 512 or size < 1024 or stream.read(1024).strip(b"\0"):
        raise InputError(path, f"shard is truncated{f' after clip {last}' if last is not None else ''}: "
                         "it ends without the tar end-of-archive blocks")
