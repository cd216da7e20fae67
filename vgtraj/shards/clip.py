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
    frames: np.ndarray  # uint8 [T,H,W,3] RGB
    meta: dict
    truth: dict[str, np.ndarray] | None = None
    # the renderer's palette indices (labels [T*H, W] uint8, palette [K,3] uint8 with frames == palette[labels]):
    # lets the writer store the paletted PNG without searching the frames for their colours; never stored
    indexed: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def height(self) -> int:
        return int(self.frames.shape[1])

    @property
    def width(self) -> int:
        return int(self.frames.shape[2])
