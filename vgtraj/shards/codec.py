"""Lossless frame encoding for shards (detection depends on exact colours).

All frames of a clip are stacked into one tall image and stored as one PNG (one image per clip keeps the
per-sample overhead low). BEV rasters have few colours, so a clip with at most 256 distinct colours is
stored as a *paletted* PNG (8-bit indices + palette): measured on real scenes at 96x54x150 it is about
half the size of an RGB PNG (e.g. 22 kB vs 43 kB at the same deflate level) and decodes faster. Clips
with more colours (generated videos) fall back to RGB PNG. Both are plain PNGs under the same key, so
any PNG decoder reads either.
"""

from __future__ import annotations

import io

import cv2
import numpy as np

FRAMES_EXT = "frames.png"
_LEVEL = 6


def encode_frames(frames: np.ndarray) -> tuple[str, bytes]:
    """uint8 RGB [T,H,W,3] -> (sample key extension, bytes)."""
    if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be uint8 [T,H,W,3], got {frames.dtype} {frames.shape}")
    t, h, w, _ = frames.shape
    flat = frames.reshape(t * h * w, 3)
    packed = (flat[:, 0].astype(np.uint32) << 16) | (flat[:, 1].astype(np.uint32) << 8) | flat[:, 2]
    # flat-colour frames are long runs: find colours and indices per run (5x faster than np.unique)
    starts = np.flatnonzero(np.r_[True, packed[1:] != packed[:-1]])
    colours = np.unique(packed[starts])
    if len(colours) <= 256:
        from PIL import Image

        runs = np.diff(np.r_[starts, len(packed)])
        index = np.repeat(np.searchsorted(colours, packed[starts]).astype(np.uint8), runs)
        image = Image.fromarray(index.reshape(t * h, w), "P")
        rgb = np.stack([(colours >> 16) & 255, (colours >> 8) & 255, colours & 255], 1).astype(np.uint8)
        image.putpalette(rgb.ravel().tolist())
        buf = io.BytesIO()
        image.save(buf, "PNG", compress_level=_LEVEL)
        return FRAMES_EXT, buf.getvalue()
    tall = np.ascontiguousarray(frames.reshape(t * h, w, 3)[..., ::-1])  # RGB -> BGR for OpenCV
    ok, buf = cv2.imencode(".png", tall, [cv2.IMWRITE_PNG_COMPRESSION, _LEVEL])
    if not ok:
        raise ValueError("PNG encoding failed")
    return FRAMES_EXT, buf.tobytes()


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
