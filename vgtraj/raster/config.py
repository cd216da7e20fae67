"""RasterConfig: every choice that shapes a BEV clip, loaded from a YAML preset in ``conf/raster/``
(shipped with the package, see ``vgtraj.presets``).

The frame is ego-centred and ego-up: ``height`` rows along the ego heading, ``width`` columns across.
Either give ``height``/``width`` explicitly, or a metric window (``window_along_m``/``window_across_m``)
from which the frame size follows at the chosen pixels per metre, rounded to even integers so the ego
centre falls on a pixel corner (scale-sweep presets keep the window fixed and vary ``ppm``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from vgtraj.errors import InputError, VgtrajError
from vgtraj.presets import preset_file

DEFAULT_PALETTE = {
    "background": [255, 255, 255],
    "lane": [200, 200, 200],
    "ego": [0, 0, 0],
    "red": [255, 0, 0],
    "yellow": [255, 210, 0],
    "green": [0, 200, 0],
}


@dataclass
class RasterConfig:
    height: int = 96
    width: int = 54
    ppm_along: float = 5.0  # pixels per metre along the ego heading (image rows)
    ppm_across: float = 5.0  # pixels per metre across it (image columns)
    fps: float = 10.0
    clip_seconds: float = 15.0
    stride_seconds: float = 5.0  # between window starts in long scenes
    min_seconds: float = 0.0  # scenes shorter than a clip are kept whole unless shorter than this
    lane_width_m: float = 1.5
    light_diameter_m: float = 2.0
    turn_threshold_deg: float = 30.0  # ego heading change over a window that makes it "turning"
    turn_fraction: float = 0.4  # target share of turning clips (None/negative: keep the natural mix)
    turn_balance: str = "oversample"  # how to reach it: oversample | undersample | off (vgtraj.raster.windows)
    repeat_shift_seconds: float = 1.0  # spacing of the shifted starts a repeated window may take
    map_supersample: int = 2  # map canvas resolution x output resolution: lane edges within 1/(2*this) px
    map_tile_m: float = 64.0  # ego travel covered by one static map canvas before a new one is drawn
    lane_types: list[str] | None = None  # draw only these Scenario.lane_types (None: every map feature)
    palette: dict[str, list[int]] = field(default_factory=lambda: {k: list(v) for k, v in DEFAULT_PALETTE.items()})
    name: str = "custom"

    def __post_init__(self):
        self.height, self.width = int(self.height), int(self.width)
        self.ppm_along, self.ppm_across, self.fps = float(self.ppm_along), float(self.ppm_across), float(self.fps)
        self.map_supersample = int(self.map_supersample)
        problems = []
        if self.height < 4 or self.width < 4:
            problems.append(f"frame {self.height}x{self.width} is too small")
        for key in ("ppm_along", "ppm_across", "fps", "clip_seconds", "stride_seconds", "lane_width_m",
                    "light_diameter_m", "map_tile_m"):
            if not float(getattr(self, key)) > 0:
                problems.append(f"{key} must be positive, got {getattr(self, key)!r}")
        if self.turn_balance not in ("oversample", "undersample", "off"):
            problems.append(f"turn_balance must be oversample, undersample or off, got {self.turn_balance!r}")
        if not float(self.repeat_shift_seconds) > 0:
            problems.append(f"repeat_shift_seconds must be positive, got {self.repeat_shift_seconds!r}")
        if int(self.map_supersample) < 1:
            problems.append("map_supersample must be >= 1")
        palette = {k: list(v) for k, v in DEFAULT_PALETTE.items()}
        palette.update({k: [int(c) for c in v] for k, v in (self.palette or {}).items()})
        self.palette = palette
        if problems:
            raise VgtrajError(f"raster config {self.name}: " + "; ".join(problems))

    @property
    def clip_frames(self) -> int:
        return int(round(self.clip_seconds * self.fps))

    @property
    def window_m(self) -> tuple[float, float]:
        """Metric extent (along, across) of one frame."""
        return self.height / self.ppm_along, self.width / self.ppm_across

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict, name: str = "custom") -> RasterConfig:
        data = dict(data)
        ppm = data.pop("ppm", None)
        if ppm is not None:
            data.setdefault("ppm_along", ppm)
            data.setdefault("ppm_across", ppm)
        along, across = data.pop("window_along_m", None), data.pop("window_across_m", None)
        if along is not None and "height" not in data:
            data["height"] = _even(along * float(data.get("ppm_along", 5.0)))
        if across is not None and "width" not in data:
            data["width"] = _even(across * float(data.get("ppm_across", 5.0)))
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise VgtrajError(f"raster config {name}: unknown keys {unknown}; known: {sorted(known)}")
        data.setdefault("name", name)
        return cls(**data)


def _even(value: float) -> int:
    return max(2, 2 * int(round(value / 2.0)))


def load_raster_config(name_or_path: str | Path | None = "paper", **overrides) -> RasterConfig:
    """A preset name (``paper``, ``scale_3`` ...) or a YAML path -> RasterConfig; ``overrides`` win."""
    if isinstance(name_or_path, RasterConfig):
        return dataclasses.replace(name_or_path, **overrides) if overrides else name_or_path
    path = preset_file("raster", "paper" if name_or_path is None else name_or_path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise InputError(path, f"not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(path, "a raster config must be a YAML mapping")
    data.update({k: v for k, v in overrides.items() if v is not None})
    return RasterConfig.from_dict(data, name=path.stem)
