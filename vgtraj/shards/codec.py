"""Lossless frame encoding for shards (detection depends on exact colours).

All frames of a clip are stacked into one tall image and stored as PNG: flat-colour rasters deflate
very well and one image per clip keeps per-sample overhead low.
"""

from __future__ import annotations

import cv2
import numpy as np

FRAMES_EXT = "frames.png"


def encode_frames(frames: np.ndarray) -> tuple[str, bytes]:
    """uint8 RGB [T,H,W,3] -> (sample key extension, bytes)."""
    if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be uint8 [T,H,W,3], got {frames.dtype} {frames.shape}")
    t, h, w, _ = frames.shape
    tall = np.ascontiguousarray(frames.reshape(t * h, w, 3)[..., ::-1])  # RGB -> BGR for OpenCV
    ok, buf = cv2.imencode(".png", tall, [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not ok:
        raise ValueError("PNG encoding failed")
    return FRAMES_EXT, buf.tobytes()


def decode_frames(ext: str, data: bytes, height: int, num_frames: int) -> np.ndarray:
    """Inverse of :func:`encode_frames`; height and frame count come from the clip's meta."""
    if ext != FRAMES_EXT:
        raise ValueError(f"unknown frame encoding {ext!r}")
    tall = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if tall is None:
        raise ValueError("frames are not a decodable PNG")
    if tall.shape[0] != height * num_frames:
        raise ValueError(f"frames image has {tall.shape[0]} rows, meta says {num_frames} x {height}")
    return np.ascontiguousarray(tall[..., ::-1]).reshape(num_frames, height, tall.shape[1], 3)
