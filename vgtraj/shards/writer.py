"""Atomic shard writing: a shard exists under its final name only when it is complete."""

from __future__ import annotations

import io
import json
import os
import zipfile
from collections.abc import Iterable

import numpy as np

from vgtraj.fileio import atomic_path
from vgtraj.shards.clip import Clip
from vgtraj.shards.codec import encode_frames


def clip_to_sample(clip: Clip) -> dict:
    ext, data = encode_frames(None if clip.indexed is not None else clip.frames, clip.indexed)
    meta = dict(clip.meta)
    meta.setdefault("num_frames", clip.num_frames)
    meta.setdefault("height", clip.height)
    meta.setdefault("width", clip.width)
    sample = {"__key__": clip.key, ext: data, "meta.json": json.dumps(meta, sort_keys=True).encode()}
    if clip.truth is not None:
        sample["truth.npz"] = npz_bytes(clip.truth)
    return sample


def npz_bytes(arrays: dict[str, np.ndarray], level: int = 1) -> bytes:
    """An ``.npz`` that ``np.load`` reads, deflated at ``level``: ``np.savez_compressed`` always uses
    level 6, ~3x slower for truth tables that come out only ~10 % smaller."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=level) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()


def write_shard(path: str | os.PathLike, clips: Iterable[Clip]) -> int:
    """Write clips to ``path`` atomically (tmp + fsync + rename); return the number of clips.

    A crash leaves only a ``*.tmp`` file, which readers ignore and a rerun overwrites.
    """
    import webdataset as wds  # imports torch: keep it off the CLI's start-up path

    count = 0
    with atomic_path(path, fsync=True) as tmp, open(tmp, "wb") as stream, wds.TarWriter(stream) as sink:
        for clip in clips:
            sink.write(clip_to_sample(clip))
            count += 1
    return count
