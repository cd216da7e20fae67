"""Synthetic clips with known objects, drawn by the clip contract, for tests and ``bench extract``.

Objects are given directly in the ego frame per frame, so tests state exactly what the detector and
tracker must recover (no rasterizer or scenario source needed). Drawing follows the pipeline
conventions: white background, grey lanes first, agents as filled rotated rectangles (ego black),
signal discs last; sub-pixel vertex placement (``cv2.fillPoly`` with a fractional shift).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vgtraj.extract.detect import FALLBACK_PALETTE, SIGNALS
from vgtraj.shards.clip import Clip

_SHIFT = 4  # 1/16-pixel vertex precision


@dataclass
class Box:
    """One agent track: per-frame ego-frame centre, heading; constant size; ``None`` rows = absent."""

    id: str
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    length: float = 4.5
    width: float = 1.9
    color: tuple = (60, 90, 220)
    agent_type: int = 0


@dataclass
class Light:
    """A signal disc; ``x``/``y`` scalars or per-frame arrays (a light static in the world moves in the ego frame)."""

    x: float | np.ndarray
    y: float | np.ndarray
    state: np.ndarray  # [T] LightState codes (0 = not drawn)


def _px(x, y, h, w, ppm):
    return w / 2 - np.asarray(y) * ppm, h / 2 - np.asarray(x) * ppm  # (col, row)


def _corners(x, y, heading, length, width):
    c, s = np.cos(heading), np.sin(heading)
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [length / 2, width / 2]
    return np.stack([x + half[:, 0] * c - half[:, 1] * s, y + half[:, 0] * s + half[:, 1] * c], 1)


def render(boxes: list[Box], lights: list[Light] = (), num_frames: int | None = None, height: int = 96,
           width: int = 54, ppm: float = 5.0, fps: float = 10.0, ego_size=(4.6, 1.9), lanes=(),
           key: str = "synthetic", palette: dict | None = None) -> Clip:
    """Draw a clip; ``truth`` follows the clip contract (the ego is agent ``ego``)."""
    pal = dict(FALLBACK_PALETTE, **(palette or {}))
    t = num_frames or (len(boxes[0].x) if boxes else len(lights[0].state))
    frames = np.empty((t, height, width, 3), np.uint8)
    frames[:] = pal["background"]
    ego = Box("ego", np.zeros(t), np.zeros(t), np.zeros(t), *ego_size, color=tuple(pal["ego"]))
    truth = {k: [] for k in ("agent_frame", "agent_id", "agent_type", "agent_is_ego", "agent_x", "agent_y",
                             "agent_heading", "agent_length", "agent_width", "agent_visible",
                             "light_frame", "light_index", "light_x", "light_y", "light_px_col", "light_px_row",
                             "light_state")}
    scale = 1 << _SHIFT
    for f in range(t):
        img = frames[f]
        for lane in lanes:  # [K,2] ego-frame polyline, drawn first
            col, row = _px(lane[:, 0], lane[:, 1], height, width, ppm)
            pts = np.rint(np.stack([col, row], 1) * scale).astype(np.int32)
            cv2.polylines(img, [pts], False, pal["lane"], max(1, int(round(1.5 * ppm))), cv2.LINE_8, _SHIFT)
        for b in [*boxes, ego]:
            if not np.isfinite(b.x[f]):
                continue
            # fillPoly also paints the outline, inflating a box by ~1 px: draw it 1 px smaller
            corners = _corners(b.x[f], b.y[f], b.heading[f], b.length - 1 / ppm, b.width - 1 / ppm)
            col, row = _px(corners[:, 0], corners[:, 1], height, width, ppm)
            inside = ((col >= 0) & (col <= width) & (row >= 0) & (row <= height)).all()
            pts = np.rint(np.stack([col, row], 1) * scale - scale / 2).astype(np.int32)
            cv2.fillPoly(img, [pts], tuple(int(c) for c in b.color), cv2.LINE_8, _SHIFT)
            for k, v in (("agent_frame", f), ("agent_id", b.id), ("agent_type", b.agent_type),
                         ("agent_is_ego", b is ego), ("agent_x", b.x[f]), ("agent_y", b.y[f]),
                         ("agent_heading", b.heading[f]), ("agent_length", b.length),
                         ("agent_width", b.width), ("agent_visible", 1.0 if inside else 0.5)):
                truth[k].append(v)
        for i, lt in enumerate(lights):
            if lt.state[f] <= 0:
                continue
            lx, ly = float(np.broadcast_to(lt.x, (t,))[f]), float(np.broadcast_to(lt.y, (t,))[f])
            col, row = _px(lx, ly, height, width, ppm)
            centre = (int(round((col - 0.5) * scale)), int(round((row - 0.5) * scale)))
            cv2.circle(img, centre, int(round(ppm * scale)), pal[SIGNALS[lt.state[f] - 1]], -1, cv2.LINE_8, _SHIFT)
            for k, v in (("light_frame", f), ("light_index", i), ("light_x", lx), ("light_y", ly),
                         ("light_px_col", col), ("light_px_row", row), ("light_state", lt.state[f])):
                truth[k].append(v)
    dtypes = dict(agent_frame=np.int32, agent_id=str, agent_type=np.int8, agent_is_ego=bool,
                  light_frame=np.int32, light_index=np.int32, light_state=np.int8)
    truth = {k: np.asarray(v, dtypes.get(k, np.float32)) for k, v in truth.items()}
    meta = dict(clip_id=key, source="synthetic", height=height, width=width, ppm_along=ppm, ppm_across=ppm,
                fps=fps, num_frames=t, palette=pal, agent_colors={b.id: list(b.color) for b in boxes})
    return Clip(key=key, frames=frames, meta=meta, truth=truth)


def moving_box(id: str, t: int, x0: float, y0: float, vx: float, vy: float = 0.0, ax: float = 0.0,
               fps: float = 10.0, **kw) -> Box:
    """A box moving with constant acceleration in the ego frame, heading along its velocity."""
    s = np.arange(t) / fps
    x = x0 + vx * s + 0.5 * ax * s**2
    y = y0 + vy * s
    heading = np.full(t, np.arctan2(vy, vx + ax * s.mean()) if (vx or vy or ax) else 0.0)
    return Box(id, x, y, heading, **kw)


def traffic_clips(count: int, seed: int = 0, num_frames: int = 150, fps: float = 10.0) -> list[Clip]:
    """Random two-lane traffic around a moving ego (lead car, oncoming cars, parked cars, a light)."""
    rng = np.random.default_rng(seed)
    clips = []
    for i in range(count):
        ego_v = rng.uniform(0, 10)
        boxes = [moving_box("lead", num_frames, rng.uniform(5.5, 6.5), 0.0, rng.uniform(-0.05, 0.2), fps=fps,
                            color=(70, 80, 230))]
        for k in range(3):  # oncoming, spaced along the clip
            boxes.append(moving_box(f"on{k}", num_frames, 12 + 25 * k, 3.5, -ego_v - rng.uniform(3, 8), fps=fps,
                                    color=(200, 60, 220 - 40 * k)))
        for k in range(2):  # parked on the right: static in the world
            boxes.append(moving_box(f"park{k}", num_frames, 5 + 12 * k, -3.8, -ego_v, fps=fps, color=(60, 200, 230)))
        boxes.append(moving_box("ped", num_frames, 9.0, -1.6, -ego_v + 1.2, fps=fps, length=0.6, width=0.6,
                                color=(150, 60, 240), agent_type=1))
        s = np.arange(num_frames) / fps
        light = Light(15 - ego_v * s, 1.75, np.full(num_frames, 1 + i % 3, np.int8))
        lanes = [np.array([[-20.0, 0.0], [20.0, 0.0]]), np.array([[-20.0, 3.5], [20.0, 3.5]])]
        clips.append(render(boxes, [light], num_frames, fps=fps, lanes=lanes, key=f"traffic{seed}_{i:03d}"))
    return clips
