"""Atomic shard writing: a shard exists under its final name only when it is complete."""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from collections.abc import Iterable

import numpy as np
from isal import isal_zlib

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


STORE_BELOW = 256  # bytes of column data under which a truth member is stored, not deflated
_DOS_DATE = (1 << 5) | 1  # 1980-01-01 00:00: a fixed member date, so equal truth gives equal bytes
_LOCAL, _CENTRAL, _END = struct.Struct("<IHHHHHIIIHH"), struct.Struct("<IHHHHHHIIIHHHHHII"), struct.Struct("<IHHHHIIH")
_ZIP_LIMIT = 0xFFFF_FFFF  # sizes and offsets past this need zip64 records, which no clip's truth comes near


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An ``.npz`` that ``np.load`` (any zip reader) reads: one ``.npy`` member per column.

    The archive is assembled here, as the frames' PNG is (``shards.codec``): written through ``zipfile``
    and zlib level 1, the truth was ~10 % of a dataset build's time (a sampling profile of
    ``build_dataset`` on the shared real scenes), most of it zipfile's per-member Python and zlib. Raw
    ISA-L level 1 members behind headers packed here are ~3x faster (2.3 -> 0.7 ms per 150-frame clip,
    minimum of 25 interleaved rounds in one process) and ~4 % smaller. Member dates are fixed, so equal
    truth gives equal bytes. Columns under ``STORE_BELOW`` bytes (empty light tables, mostly) are
    stored, not deflated.
    """
    parts, central, offset = [], [], 0
    for name, value in arrays.items():
        value = np.asanyarray(value)
        if value.dtype.hasobject:
            raise ValueError(f"truth column {name!r} holds Python objects ({value.dtype}); .npy members must not")
        if not value.flags.c_contiguous:
            value = value.copy(order="C")
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, np.lib.format.header_data_from_array_1_0(value))
        raw = header.getvalue() + value.tobytes()
        method, body = (0, raw) if value.nbytes < STORE_BELOW else (8, isal_zlib.compress(raw, 1, wbits=-15))
        member = f"{name}.npy".encode()
        flags = 0 if member.isascii() else 0x800  # bit 11: the name is UTF-8
        crc = zlib.crc32(raw)
        if offset + len(body) + len(raw) > _ZIP_LIMIT or len(central) == 0xFFFF:
            raise ValueError(f"truth of {len(arrays)} columns passes the zip format's 4 GiB / 65,535-member limits")
        local = _LOCAL.pack(0x04034B50, 20, flags, method, 0, _DOS_DATE, crc, len(body), len(raw), len(member), 0)
        central.append(_CENTRAL.pack(0x02014B50, 20, 20, flags, method, 0, _DOS_DATE, crc, len(body), len(raw),
                                     len(member), 0, 0, 0, 0, 0, offset) + member)
        parts += [local, member, body]
        offset += len(local) + len(member) + len(body)
    directory = b"".join(central)
    parts += [directory, _END.pack(0x06054B50, 0, 0, len(central), len(central), len(directory), offset, 0)]
    return b"".join(parts)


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
