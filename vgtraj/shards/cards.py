"""Data cards: per-clip statistics, their merge, and the DATA_CARD.md written beside a built dataset.

Statistics come from each clip's ``meta`` and ``truth`` (so they can be recomputed from shards alone):
clips, frames, turning share, agents per frame (non-ego agents drawn), light-state counts (drawn
light-frames per state), and the parameters and command that rebuild the dataset.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from vgtraj.fileio import atomic_write

_HIST = 64  # agents-per-frame histogram bins (the last one collects everything above)
_LIGHTS = {1: "red", 2: "yellow", 3: "green"}


def clip_stats(clip) -> dict:
    """Small JSON-able summary of one clip (what the card needs)."""
    meta, truth = clip.meta, clip.truth or {}
    t = int(meta.get("num_frames", clip.num_frames))
    hist = np.zeros(_HIST, int)
    lights = {name: 0 for name in _LIGHTS.values()}
    if "agent_frame" in truth:
        others = truth["agent_frame"][~truth["agent_is_ego"]]
        per_frame = np.bincount(others, minlength=t)[:t]
        hist = np.bincount(np.minimum(per_frame, _HIST - 1), minlength=_HIST)
    if "light_state" in truth:
        for code, name in _LIGHTS.items():
            lights[name] = int((truth["light_state"] == code).sum())
    return {"key": clip.key, "scenario_id": meta.get("scenario_id"), "source": meta.get("source"),
            "frames": t, "turning": bool(meta.get("turning")), "whole_scene": bool(meta.get("whole_scene")),
            "repeat": bool(meta.get("repeat")), "duplicate": bool(meta.get("duplicate")),
            "agents_hist": hist.tolist(), "lights": lights}


def merge_stats(rows: list[dict]) -> dict:
    hist = np.zeros(_HIST, int)
    lights = {name: 0 for name in _LIGHTS.values()}
    sources: dict[str, int] = {}
    for r in rows:
        hist += np.asarray(r["agents_hist"], int)
        for k, v in r["lights"].items():
            lights[k] += v
        sources[r["source"]] = sources.get(r["source"], 0) + 1
    frames = int(sum(r["frames"] for r in rows))
    counts = np.arange(_HIST)
    n_frames = max(1, int(hist.sum()))
    cum = np.cumsum(hist)
    return {
        "clips": len(rows),
        "frames": frames,
        "clips_turning": int(sum(r["turning"] for r in rows)),
        "turning_fraction": round(sum(r["turning"] for r in rows) / len(rows), 4) if rows else None,
        "whole_scene_clips": int(sum(r["whole_scene"] for r in rows)),
        "repeats": int(sum(r.get("repeat", False) for r in rows)),
        "repeats_duplicate": int(sum(r.get("duplicate", False) for r in rows)),
        "frames_per_clip": sorted({r["frames"] for r in rows}),
        "agents_per_frame": {
            "mean": round(float((hist * counts).sum() / n_frames), 3),
            "median": int(np.searchsorted(cum, n_frames / 2)) if hist.sum() else 0,
            "max": int(counts[hist > 0].max()) if hist.sum() else 0,
        },
        "light_frames": lights,
        "sources": sources,
        "scenarios_used": len({(r["source"], r["scenario_id"]) for r in rows}),
    }


def write_card(path: str | os.PathLike, manifest: dict) -> None:
    """DATA_CARD.md from a manifest (written atomically)."""
    c, cfg = manifest["counts"], manifest["config"]
    apf = c.get("agents_per_frame", {})
    natural = c.get("natural_turning_fraction")
    lines = [
        "# Data card: BEV occupancy clips",
        "",
        f"Built {manifest['created']} by `vgtraj rasterize` (raster preset `{cfg.get('name')}`).",
        "",
        "## Contents",
        "",
        "| statistic | value |",
        "|---|---|",
        f"| clips | {c['clips']} |",
        f"| frames | {c['frames']} |",
        f"| frames per clip | {', '.join(map(str, c['frames_per_clip']))} |",
        f"| scenes read / skipped (bad) / used | {c.get('scenarios')} / {c.get('skipped')} / {c.get('scenarios_used')} |",
        f"| candidate windows (turning) | {c.get('windows')} ({c.get('windows_turning')}) |",
        f"| turning fraction: natural / target / achieved | {natural} / {cfg.get('turn_fraction')} / {c['turning_fraction']} |",
        f"| turn balance: mode / repeats (duplicates) / windows dropped | {cfg.get('turn_balance', 'undersample')} / "
        f"{c.get('repeats', 0)} ({c.get('repeats_duplicate', 0)}) / {c.get('windows_dropped', 0)} |",
        f"| whole-scene clips (scene shorter than a clip) | {c['whole_scene_clips']} |",
        f"| agents per frame (non-ego): mean / median / max | {apf.get('mean')} / {apf.get('median')} / {apf.get('max')} |",
        f"| drawn light-frames red / yellow / green | {c['light_frames']['red']} / {c['light_frames']['yellow']} / {c['light_frames']['green']} |",
        f"| sources | {', '.join(f'{k}: {v}' for k, v in sorted(c['sources'].items()))} |",
        f"| shards | {len(manifest['shards'])} ({c.get('bytes_per_clip')} bytes per clip) |",
        "",
        "## Raster parameters",
        "",
        f"{cfg['height']}x{cfg['width']} px (rows along the ego heading, ego facing up), "
        f"{cfg['ppm_along']} / {cfg['ppm_across']} px/m along / across, {cfg['fps']} fps, "
        f"{cfg['clip_seconds']} s clips every {cfg['stride_seconds']} s, lanes {cfg['lane_width_m']} m, "
        f"light discs {cfg['light_diameter_m']} m, turning = heading change > {cfg['turn_threshold_deg']} deg, "
        f"scenes shorter than {cfg['min_seconds']} s dropped.",
        "",
        "Repeats are turning (or, above the target, straight) windows shown again to reach the target share: "
        "at a shifted start of the same scene where one is free, else the same window (meta `duplicate`, "
        "own agent colours). Every clip's meta has `repeat`, `repeat_of` and `split_group` (source:scenario); "
        "a window and its repeats are always in one shard, so split by shard or by `split_group`.",
        "",
        "Palette (RGB): " + ", ".join(f"{k} {v}" for k, v in cfg["palette"].items())
        + "; other agents: seeded colours from the band in `vgtraj/raster/colors.py`.",
        "",
        "## Inputs",
        "",
        f"{len(manifest['inputs'])} files, e.g. " + ", ".join(f"`{Path(p).name}`" for p in manifest["inputs"][:5]),
        "",
        "## Rebuild",
        "",
        "```",
        manifest.get("command") or "vgtraj rasterize INPUT... --out DIR",
        "```",
        "",
        "Checksums (sha256) of every shard are in `manifest.json`. Licences follow the inputs "
        "(e.g. the Waymo Open Dataset licence for WOMD scenes).",
        "",
    ]
    atomic_write(path, "\n".join(lines))
