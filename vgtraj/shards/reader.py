"""Reading shards: path expansion, sample decoding, and a plain iterator over clips.

Training builds its own WebDataset pipeline (node/worker splitting) and reuses :func:`decode_sample`.
"""

from __future__ import annotations

import glob
import io
import json
import os
import tarfile
from collections.abc import Iterable, Iterator

import numpy as np
from braceexpand import braceexpand

from vgtraj.errors import InputError
from vgtraj.shards.clip import Clip
from vgtraj.shards.codec import decode_frames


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
    return out


def sample_meta(sample: dict, source: str = "<shard>") -> dict:
    """A raw sample's meta, with the sizes every reader needs (num_frames, height, width) as ints.

    Raises InputError naming the shard and the clip, so callers that skip bad clips can count them.
    """
    key = sample.get("__key__", "?")
    try:
        meta = json.loads(sample["meta.json"])
        for name in ("num_frames", "height", "width"):
            meta[name] = int(meta[name])
    except (KeyError, ValueError, TypeError) as exc:  # JSONDecodeError is a ValueError
        raise InputError(sample.get("__url__", source), f"clip {key} has no usable meta: {exc}", record=key) from None
    return meta


def decode_sample(sample: dict, source: str = "<shard>") -> Clip:
    """A raw WebDataset sample (bytes per key) -> Clip; raises InputError naming shard and key."""
    key = sample.get("__key__", "?")
    where = sample.get("__url__", source)
    meta = sample_meta(sample, source)
    try:
        frame_keys = [k for k in sample if k.startswith("frames.")]
        if len(frame_keys) != 1:
            raise ValueError(f"expected one frames.* entry, found {frame_keys}")
        frames = decode_frames(frame_keys[0], sample[frame_keys[0]], meta["height"], meta["num_frames"])
        truth = None
        if "truth.npz" in sample:
            with np.load(io.BytesIO(sample["truth.npz"]), allow_pickle=False) as z:
                truth = {k: z[k] for k in z.files}
    except (KeyError, ValueError, OSError) as exc:
        raise InputError(where, f"clip {key} is unreadable: {exc}", record=key) from None
    return Clip(key=key, frames=frames, meta=meta, truth=truth)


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
    """Raw samples (bytes per key) of one shard, grouped by key; a truncated tar raises InputError.

    Callers that want to skip one bad clip and keep reading its shard decode these themselves."""
    try:
        tar = tarfile.open(path, "r")
    except tarfile.TarError as exc:
        raise InputError(path, f"not a tar shard: {exc}") from None
    with tar:
        current: dict | None = None
        try:
            for member in tar:
                if not member.isfile():
                    continue
                name = member.name
                base = os.path.basename(name)
                key, _, ext = base.partition(".")
                key = os.path.join(os.path.dirname(name), key) if os.path.dirname(name) else key
                if current is not None and current["__key__"] != key:
                    yield current
                    current = None
                if current is None:
                    current = {"__key__": key, "__url__": path}
                current[ext] = tar.extractfile(member).read()
        except tarfile.TarError as exc:
            raise InputError(path, f"shard is truncated or corrupt: {exc}") from None
        if current is not None:
            yield current
