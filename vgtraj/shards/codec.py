"""Lossless frame encoding for shards (detection depends on exact colours).

All frames of a clip are stacked into one tall image and stored as one PNG (one image per clip keeps the
per-sample overhead low). BEV rasters have few colours, so a clip with at most 256 distinct colours is
stored as a *paletted* PNG (8-bit indices + palette); clips with more colours (generated videos) fall
back to RGB PNG. Both are plain PNGs under the same key, so any PNG decoder reads either.

Why the paletted PNG is assembled here rather than by PIL: encoding was ~70 % of a dataset build's CPU
time. The renderer already holds the palette indices (``Clip.indexed``), so no colour search is needed,
and the index rows are deflated by ISA-L (``isal``), a standard zlib stream ~3x faster than zlib's
fastest level. Measured by `vgtraj bench raster --codecs` on the shared real scenes (96x54, 150-frame
clips, medians of CPU time, machine shared; every choice decodes to the exact frames):

=======================================================  ==============  =========
encoding (from the renderer's labels)                     frames/CPU-s   kB / clip
=======================================================  ==============  =========
paletted PNG, ISA-L level 1 (chosen)                            ~217k       38.0
paletted PNG, ISA-L level 3                                      ~86k       31.0
paletted PNG, zlib level 1 / level 6                        ~66k / 27k    37.0 / 16.3
paletted PNG, PIL level 6 (before; plus a colour search)         ~25k       14.9
paletted PNG, PIL level 1                                        ~49k       33.6
RGB PNG, OpenCV level 1                                          ~10k       62.0
=======================================================  ==============  =========

PNG row filters (Sub/Up, tried with OpenCV and ISA-L) cost speed and saved at most ~13 %: deflate's
32 kB window spans ~6 frames of 96x54 indices, so unfiltered rows already match the same rows of the
previous frames. The price of speed is size: a 20k-clip dataset holds ~0.8 GB of frames (zlib level 6:
~0.3 GB), while encoding takes ~5 % of a build's CPU time instead of ~30 % at zlib level 6.
"""

from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np
from isal import isal_zlib

FRAMES_EXT = "frames.png"
INDEX_OFFSET = 16


def isal_level1(raw: bytes) -> bytes:
    """The chosen deflate: ISA-L level 1 as a zlib stream (what a PNG's IDAT holds)."""
    return isal_zlib.compress(raw, 1)
_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def encode_frames(frames: np.ndarray | None, indexed: tuple[np.ndarray, np.ndarray] | None = None
                  ) -> tuple[str, bytes]:
    """uint8 RGB [T,H,W,3] (or ``indexed`` = (labels [T,H,W] uint8, palette [K,3] uint8)) -> (extension, bytes)."""
    if indexed is not None:
        labels, palette = indexed
        return FRAMES_EXT, paletted_png(labels.reshape(-1, labels.shape[-1]), palette)
    if frames is None or frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be uint8 [T,H,W,3], got {getattr(frames, 'dtype', None)} "
                         f"{getattr(frames, 'shape', None)}")
    t, h, w, _ = frames.shape
    flat = frames.reshape(t * h * w, 3)
    packed = (flat[:, 0].astype(np.uint32) << 16) | (flat[:, 1].astype(np.uint32) << 8) | flat[:, 2]
    # flat-colour frames are long runs: find colours and indices per run (5x faster than np.unique)
    starts = np.flatnonzero(np.r_[True, packed[1:] != packed[:-1]])
    colours = np.unique(packed[starts])
    if len(colours) <= 256:
        runs = np.diff(np.r_[starts, len(packed)])
        index = np.repeat(np.searchsorted(colours, packed[starts]).astype(np.uint8), runs)
        rgb = np.stack([(colours >> 16) & 255, (colours >> 8) & 255, colours & 255], 1).astype(np.uint8)
        return FRAMES_EXT, paletted_png(index.reshape(t * h, w), rgb)
    tall = np.ascontiguousarray(frames.reshape(t * h, w, 3)[..., ::-1])  # RGB -> BGR for OpenCV
    ok, buf = cv2.imencode(".png", tall, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise ValueError("PNG encoding failed")
    return FRAMES_EXT, buf.tobytes()


def paletted_png(labels: np.ndarray, palette: np.ndarray, deflate=isal_level1) -> bytes:
    """An 8-bit paletted PNG of ``labels`` [rows, cols] whose colours are ``palette[labels]``.

    Every row gets filter type 0 (none); the palette is cut to the highest label used. Indices are
    stored ``INDEX_OFFSET`` higher (unused black entries fill the palette's start): ISA-L's level-1
    deflate packs long runs of 0x00 or 0x01 bytes ~2.4x worse than runs of other bytes (measured: 60 kB
    vs 25 kB for one real 150-frame clip whose background is label 0).
    """
    if labels.dtype != np.uint8 or labels.ndim != 2:
        raise ValueError(f"labels must be uint8 [rows, cols], got {labels.dtype} {labels.shape}")
    rows, cols = labels.shape
    used = int(labels.max()) + 1 if labels.size else 1
    palette = np.asarray(palette, np.uint8).reshape(-1, 3)
    if len(palette) < used:
        raise ValueError(f"label {used - 1} has no palette entry ({len(palette)} colours)")
    offset = min(INDEX_OFFSET, 256 - used)
    scan = np.zeros((rows, cols + 1), np.uint8)
    np.add(labels, offset, out=scan[:, 1:], dtype=np.uint8)
    palette = np.concatenate([np.zeros((offset, 3), np.uint8), palette[:used]])
    raw = scan.tobytes()
    data = deflate(raw)  # any zlib-format compressor: isal_level1, or e.g. lambda b: zlib.compress(b, 6)
    header = struct.pack(">IIBBBBB", cols, rows, 8, 3, 0, 0, 0)  # bit depth 8, colour type 3 (palette)
    return b"".join([_SIGNATURE, _chunk(b"IHDR", header), _chunk(b"PLTE", palette.tobytes()),
                     _chunk(b"IDAT", data), _chunk(b"IEND", b"")])


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def decode_frames(ext: str, data: bytes, height: int, num_frames: int) -> np.ndarray:
    """Inverse of :func:`encode_frames`; height and frame count come from the clip's meta."""
    if ext != FRAMES_EXT:
        raise ValueError(f"unknown frame encoding {ext!r}")
    tall = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)  # expands palettes to BGR
    if tall is None:
        raise ValueError("frames are not a decodable PNG")
    if tall.shape[0] != height * num_frames:
        raise ValueError(f"frames image has {tall.shape[0]} rows, meta says {num_frames} x {height}")
    return np.ascontiguousarray(tall[..., ::-1]).reshape(num_frames, height, tall.shape[1], 3)
