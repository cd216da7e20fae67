"""Extraction over shards (worker processes, one shard per task) and its throughput benchmark."""

from __future__ import annotations

import logging
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from vgtraj.errors import InputError, VgtrajError
from vgtraj.shards import decode_sample, expand_shards, iter_clips
from vgtraj.shards.reader import iter_samples  # raw samples, so one bad clip does not end its shard

log = logging.getLogger(__name__)
COUNT_KEYS = ("clips", "frames", "detections", "ego", "agent", "light", "unknown", "noise_blobs", "skipped")


def _extract_shard(path: str, out_dir: str) -> dict:
    """Extract every clip of one shard; unreadable or malformed clips are skipped and counted."""
    from vgtraj.extract import extract_clip, write_tables

    counts = dict.fromkeys(COUNT_KEYS, 0)
    counts["errors"] = []
    try:
        for sample in iter_samples(path):
            try:
                clip = decode_sample(sample, path)
                result = extract_clip(clip)
            except InputError as exc:
                counts["skipped"] += 1
                counts["errors"].append(_one_line(f"{path} [clip {sample.get('__key__')}]: {exc.problem}"))
                continue
            write_tables(result, out_dir)
            counts["clips"] += 1
            for k, v in result.counts().items():
                counts[k] += v
    except InputError as exc:  # a corrupt shard: keep what was extracted before the damage
        counts["skipped"] += 1
        counts["errors"].append(_one_line(str(exc)))
    return counts


def _one_line(text: str) -> str:
    return " ".join(text.split())


def extract_shards(specs, out_dir, workers: int = 1, progress: bool = True) -> dict:
    """``vgtraj extract``: tables for every clip in ``specs`` under ``out_dir``; returns summary counts."""
    from tqdm import tqdm

    paths = expand_shards(specs)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    total = dict.fromkeys(COUNT_KEYS, 0)
    total["errors"] = []
    bar = tqdm(total=len(paths), desc="extract", unit="shard", disable=not progress)

    def add(counts):
        for k in COUNT_KEYS:
            total[k] += counts[k]
        total["errors"].extend(counts["errors"])
        bar.update(1)
        bar.set_postfix(clips=total["clips"], unknown=total["unknown"])

    if workers <= 1 or len(paths) == 1:
        for p in paths:
            add(_extract_shard(p, str(out_dir)))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for counts in pool.map(_extract_shard, paths, [str(out_dir)] * len(paths)):
                add(counts)
    bar.close()
    for err in total["errors"][:5]:
        log.warning("skipped: %s", err)
    if not total["clips"]:
        raise VgtrajError(f"no clip could be extracted from {', '.join(map(str, specs))}"
                          + (f" (first error: {total['errors'][0]})" if total["errors"] else ""))
    total["unknown_per_frame"] = round(total["unknown"] / max(total["frames"], 1), 4)
    total["shards"] = len(paths)
    total["errors"] = total["errors"][:20]
    return total


def bench_extract(shards=None, runs: int = 5, max_clips: int = 32, scenes=None) -> dict:
    """Median frames/s of ``extract_clip`` (detect + track + dynamics) in this one process."""
    from vgtraj.extract import extract_clip
    from vgtraj.extract.synth import traffic_clips

    if scenes:
        from vgtraj.raster.config import load_raster_config
        from vgtraj.raster.render import SceneRenderer
        from vgtraj.sources import iter_scenarios

        cfg = load_raster_config("paper")
        clips = []
        for scenario in iter_scenarios(scenes):
            renderer = SceneRenderer(scenario, cfg)
            clips.append(renderer.render(0, renderer.num_frames, whole_scene=True))
        source = " ".join(map(str, scenes)) + " (rasterized whole, paper preset)"
    elif shards:
        clips = []
        for clip in iter_clips(shards):
            clips.append(clip)
            if len(clips) >= max_clips:
                break
        source = " ".join(map(str, shards))
    else:
        clips = traffic_clips(8, seed=0)
        source = "synthetic traffic (vgtraj.extract.synth.traffic_clips)"
    if not clips:
        raise VgtrajError("no clips to benchmark")
    frames = sum(c.num_frames for c in clips)
    for clip in clips[:2]:  # warm-up (imports, caches)
        extract_clip(clip)
    times = []
    for _ in range(max(1, runs)):
        start = time.perf_counter()
        for clip in clips:
            extract_clip(clip)
        times.append(time.perf_counter() - start)
    med = statistics.median(times)
    return {"frames_per_s": round(frames / med, 1), "ms_per_frame": round(1000 * med / frames, 4),
            "runs_frames_per_s": [round(frames / t, 1) for t in times], "clips": len(clips), "frames": frames,
            "height": clips[0].height, "width": clips[0].width, "source": source}
