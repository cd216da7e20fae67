"""Atomic shard writing: a shard exists under its final name only when it is complete."""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterable

import numpy as np

from vgtraj.fileio import atomic_path
from vgtraj.shards.clip import Clip
from vgtraj.shards.codec import encode_frames


def clip_to_sample(clip: Clip) -> dict:
    ext, data = encode_frames(clip.frames)
    meta = dict(clip.meta)
    meta.setdefault("num_frames", clip.num_frames)
    meta.setdefault("height", clip.height)
    meta.setdefault("width", clip.width)
    sample = {"__key__": clip.key, ext: data, "meta.json": json.dumps(meta, sort_keys=True).encode()}
    if clip.truth is not None:
        buf = io.BytesIO()
        np.savez_compressed(buf, **clip.truth)
        sample["truth.npz"] = buf.getvalue()
    return sample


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
