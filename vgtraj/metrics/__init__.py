"""Evaluation: scene statistics from extracted tracks, divergences with floors, the eval pipeline.

Only the light modules are imported here; ``fvd`` and ``roundtrip`` (torch, motmetrics) load on demand.
"""

from vgtraj.metrics.divergence import binned_pdfs, compare, load_config, summary_table
from vgtraj.metrics.scene_stats import FEATURES, SceneStats, StatsParams, compute_stats

__all__ = [
    "FEATURES",
    "SceneStats",
    "StatsParams",
    "binned_pdfs",
    "compare",
    "compute_stats",
    "load_config",
    "summary_table",
]
