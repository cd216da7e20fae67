"""Grids of clips for eyes (and for the evaluation report): nearest-neighbour upscale, GIF or MP4."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from vgtraj.errors import VgtrajError
from vgtraj.fileio import atomic_path

_GAP = 2  # white pixels between tiles (after upscaling)


def grid_frames(clips, scale: int = 4, columns: int | None = None) -> np.ndarray:
    """Clips -> uint8 RGB [T, H', W', 3] grid video; shorter clips hold their last frame."""
    clips = list(clips)
    if not clips:
        raise VgtrajError("preview: no clips to show")
    scale = max(1, int(scale))
    t = max(c.num_frames for c in clips)
    h = max(c.height for c in clips) * scale
    w = max(c.width for c in clips) * scale
    columns = columns or int(np.ceil(np.sqrt(len(clips) * h / w)))  # roughly square output
    columns = max(1, min(columns, len(clips)))
    rows = int(np.ceil(len(clips) / columns))
    out = np.full((t, rows * (h + _GAP) - _GAP, columns * (w + _GAP) - _GAP, 3), 255, np.uint8)
    for k, clip in enumerate(clips):
        big = clip.frames.repeat(scale, axis=1).repeat(scale, axis=2)
        idx = np.minimum(np.arange(t), clip.num_frames - 1)
        r, c = divmod(k, columns)
        y, x = r * (h + _GAP), c * (w + _GAP)
        out[:, y:y + big.shape[1], x:x + big.shape[2]] = big[idx]
    return out


def write_preview(clips, path: str | os.PathLike, scale: int = 4, fps: float | None = None,
                  columns: int | None = None) -> Path:
    """Write a grid of ``clips`` to ``path`` (.gif via Pillow, .mp4 via OpenCV), atomically."""
    clips = list(clips)
    path = Path(path)
    video = grid_frames(clips, scale, columns)
    fps = float(fps or clips[0].meta.get("fps", 10))
    if path.suffix.lower() not in (".gif", ".mp4"):
        raise VgtrajError(f"{path}: preview must end in .gif or .mp4")
    with atomic_path(path, suffix=path.suffix) as tmp:
        _write_video(video, tmp, fps, path)
    return path


def _write_video(video: np.ndarray, tmp: Path, fps: float, path: Path) -> None:
    """Write ``video`` to ``tmp``: GIF via Pillow, MP4 via OpenCV, chosen by the extension of ``path``."""
    if tmp.suffix.lower() == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in video]
        images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0,
                       optimize=False, disposal=1)
    else:  # .mp4
        import cv2

        hh, ww = video.shape[1] + video.shape[1] % 2, video.shape[2] + video.shape[2] % 2  # codecs want even sizes
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (ww, hh))
        if not writer.isOpened():
            raise VgtrajError(f"{path}: OpenCV cannot write mp4 here; use a .gif file instead")
        for f in video:
            frame = np.full((hh, ww, 3), 255, np.uint8)
            frame[: f.shape[0], : f.shape[1]] = f
            writer.write(np.ascontiguousarray(frame[..., ::-1]))
        writer.release()
