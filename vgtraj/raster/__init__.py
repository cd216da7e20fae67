"""Rasterizer: Scenario -> ego-centred BEV occupancy clips, and the dataset builder around it.

Entry points: :func:`render_clip` / :class:`SceneRenderer` (render.py), :func:`load_raster_config`
(config.py, presets in ``conf/raster/``), :func:`build_dataset` (build.py, `vgtraj rasterize`) and
:func:`write_preview` (preview.py). Imported lazily so `vgtraj --help` does not load OpenCV.
"""

import importlib

_HOME = {"RasterConfig": "config", "load_raster_config": "config", "SceneRenderer": "render",
         "render_clip": "render", "build_dataset": "build", "write_preview": "preview"}
__all__ = sorted(_HOME)


def __getattr__(name):
    if name in _HOME:
        return getattr(importlib.import_module(f"vgtraj.raster.{_HOME[name]}"), name)
    raise AttributeError(f"module 'vgtraj.raster' has no attribute {name!r}")
