"""The clip contract (``shared/design/pipeline.md``) as a small dataclass.

``meta`` (JSON) keys every producer writes: ``clip_id``, ``source``, ``scenario_id``, ``height``,
``width``, ``ppm_along``, ``ppm_across`` (pixels per metre along / across the ego heading), ``fps``,
``num_frames``, ``window_start`` (source frame index), ``whole_scene`` (scene shorter than a clip,
kept whole), ``turning``, ``seed``, ``agent_colors`` ({agent id: [r,g,b]}), ``palette`` ({background,
lane, ego, red, yellow, green: [r,g,b]}); generated clips add ``generator`` ({ckpt, seed}).

``truth`` (real clips only) is a dict of equal-length columns, one row per drawn object per frame:
agents ``agent_frame`` int32, ``agent_id`` str, ``agent_type`` int8 (AgentType), ``agent_is_ego`` bool,
``agent_x/agent_y/agent_heading/agent_length/agent_width`` float32 (ego frame, m, rad),
``agent_px_col/agent_px_row/agent_px_angle/agent_px_length/agent_px_width`` float32 (image frame),
``agent_visible`` float32 (fraction of the box inside the frame); lights ``light_frame`` int32,
``light_index`` int32, ``light_x/light_y`` float32 (ego frame, m), ``light_px_col/light_px_row``
float32, ``light_state`` int8 (LightState).

Pixel convention: continuous image coordinates, pixel (r, c) covers [c, c+1) x [r, r+1); the ego centre
sits at (col, row) = (W/2, H/2); col = W/2 - y * ppm_across, row = H/2 - x * ppm_along.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Clip:
    key: str  # unique within a dataset; becomes the WebDataset __key__
    frames: np.ndarray | None  # uint8 [T,H,W,3] RGB (None with ``indexed``: made on first access)
    meta: dict
    truth: dict[str, np.ndarray] | None = None
    # the renderer's palette indices (labels [T,H,W] uint8, palette [K,3] uint8 with frames == palette[labels]):
    # the writer stores them as the paletted PNG as they are, and the RGB frames are only made if asked for
    # (a dataset build never needs them); never stored
    indexed: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)

    @property
    def num_frames(self) -> int:
        return int(self._shape[0])

    @property
    def height(self) -> int:
        return int(self._shape[1])

    @property
    def width(self) -> int:
        return int(self._shape[2])

    @property
    def _shape(self) -> tuple[int, ...]:
        rgb = self.__dict__.get("_frames")
        return rgb.shape if rgb is not None or self.indexed is None else self.indexed[0].shape


def _get_frames(clip: Clip) -> np.ndarray:
    rgb = clip.__dict__.get("_frames")
    if rgb is None and clip.indexed is not None:
        rgb = clip.__dict__["_frames"] = palette_to_rgb(*clip.indexed)
        rgb.flags.writeable = False  # made from the labels, which the writer stores: edit a copy instead
    return rgb


def palette_to_rgb(labels: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """uint8 labels [...] -> palette[labels] [..., 3]. OpenCV's ``applyColorMap`` with a user table is a
    plain lookup, ~10x faster than numpy fancy indexing."""
    import cv2

    lut = np.zeros((256, 1, 3), np.uint8)
    lut[: min(256, len(palette)), 0] = np.asarray(palette, np.uint8)[:256]
    flat = cv2.applyColorMap(np.ascontiguousarray(labels).reshape(-1, labels.shape[-1]), lut)
    return flat.reshape(*labels.shape, 3)


def _set_frames(clip: Clip, value) -> None:
    if value is not None and "indexed" in clip.__dict__:  # new frames replace the labels (not in __init__)
        clip.indexed = None
    clip.__dict__["_frames"] = value


# set after @dataclass so the generated __init__, repr and eq go through it
Clip.frames = property(_get_frames, _set_frames)
