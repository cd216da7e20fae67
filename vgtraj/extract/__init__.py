"""Extraction: BEV frames -> detected objects -> tracks -> relative dynamics -> Parquet tables.

Python API: ``extract_clip(clip) -> ExtractResult`` (``.tracks`` / ``.lights`` column dicts),
``write_tables(result, out_dir)``, ``read_tables(dir) -> (tracks, lights)``. Format: ``tables``.
"""

import importlib

_EXPORTS = {"ExtractConfig": "pipeline", "ExtractResult": "pipeline", "extract_clip": "pipeline",
            "read_tables": "tables", "write_tables": "tables"}
__all__ = sorted(_EXPORTS)


def __getattr__(name):  # lazy (PEP 562): `vgtraj extract --help` must not pay for scipy and OpenCV
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"vgtraj.extract.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'vgtraj.extract' has no attribute {name!r}")
