"""Extraction: BEV frames -> detected objects -> tracks -> relative dynamics -> Parquet tables.

Python API: ``extract_clip(clip) -> ExtractResult`` (``.tracks`` / ``.lights`` column dicts),
``write_tables(result, out_dir)``, ``read_tables(dir) -> (tracks, lights)``. Format: ``tables``.
"""

from vgtraj.extract.pipeline import ExtractConfig, ExtractResult, extract_clip
from vgtraj.extract.tables import read_tables, write_tables

__all__ = ["ExtractConfig", "ExtractResult", "extract_clip", "read_tables", "write_tables"]
