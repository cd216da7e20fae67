"""Evaluation: scene statistics from extracted tracks, divergences with floors, the eval pipeline.

Names below load on first use (PEP 562), so the CLI starts without scipy; ``fvd`` and ``roundtrip``
(torch, motmetrics) are imported by their callers.
"""

import importlib

_EXPORTS = {"binned_pdfs": "divergence", "compare": "divergence", "load_config": "divergence",
            "summary_table": "divergence", "FEATURES": "scene_stats", "SceneStats": "scene_stats",
            "StatsParams": "scene_stats", "compute_stats": "scene_stats"}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"vgtraj.metrics.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'vgtraj.metrics' has no attribute {name!r}")
