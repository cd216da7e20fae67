"""`vgtraj bench raster`: render every window of some scenes in this one process, report frames/s.

Scene loading is not timed (it is the sources' cost); per-scene setup (resampling, lane culling, map
tiles) is, as in a real build. Medians of ``runs`` runs; the CPU-time rate and the best run are given
too because wall time on a shared machine mostly measures the neighbours.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from vgtraj.errors import VgtrajError
from vgtraj.raster.config import RasterConfig

SUMO_CACHE = Path.home() / ".cache" / "vgtraj" / "bench_sumo"


def default_scenes() -> list[Path]:
    """A few SUMO scenes, simulated once and cached."""
    found = sorted(p for p in SUMO_CACHE.glob("*.pkl") if not p.name.startswith("dataset_"))
    if found:
        return found
    try:
        from vgtraj.sources.sumo import generate_scenes
    except ImportError as exc:
        raise VgtrajError(f"bench raster needs SUMO for its default scenes ({exc}); pass --scenes PATH") from None
    return generate_scenes(SUMO_CACHE, networks=2, scenes_per_network=2, seconds=20.0, seed=0)


def bench_raster(config: RasterConfig, scenes=None, runs: int = 5) -> dict:
    import cv2

    from vgtraj.raster.render import SceneRenderer
    from vgtraj.raster.resample import ego_track, resample
    from vgtraj.raster.windows import cut_windows
    from vgtraj.shards.writer import clip_to_sample
    from vgtraj.sources import iter_scenarios

    cv2.setNumThreads(1)
    paths = [Path(p) for p in scenes] if scenes else default_scenes()
    scenarios = list(iter_scenarios(paths, skip_bad=True))
    if not scenarios:
        raise VgtrajError(f"no readable scenes in {', '.join(map(str, paths))}")
    jobs = []
    for sc in scenarios:
        _, _, heading, valid = ego_track(resample(sc, config.fps))
        jobs.append((sc, cut_windows(heading, valid, config)))
    n_clips = sum(len(w) for _, w in jobs)
    n_frames = sum(x.num_frames for _, w in jobs for x in w)
    if not n_clips:
        raise VgtrajError("the scenes give no clips (all shorter than min_seconds?)")
    wall, cpu = [], []
    for _ in range(max(1, runs)):
        w0, c0 = time.perf_counter(), time.process_time()
        last = []
        for sc, windows in jobs:
            renderer = SceneRenderer(sc, config)
            last += [renderer.render(x.start, x.num_frames, seed=x.start) for x in windows]
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    sizes = [sum(len(v) for k, v in clip_to_sample(c).items() if not k.startswith("__")) for c in last]
    frame_bytes = [len(next(v for k, v in clip_to_sample(c).items() if k.startswith("frames."))) for c in last]
    med_wall, med_cpu = statistics.median(wall), statistics.median(cpu)
    return {
        "frames_per_s": round(n_frames / med_wall, 1),
        "clips_per_s": round(n_clips / med_wall, 2),
        "frames_per_cpu_s": round(n_frames / med_cpu, 1),
        "frames_per_s_best": round(n_frames / min(wall), 1),
        "height": config.height,
        "width": config.width,
        "scenes": len(scenarios),
        "clips": n_clips,
        "frames": n_frames,
        "runs": len(wall),
        "agents_per_frame": round(sum(int((~c.truth["agent_is_ego"]).sum()) for c in last) / max(1, n_frames), 2),
        "lanes_per_scene": round(sum(len(sc.lanes) for sc in scenarios) / len(scenarios), 1),
        "bytes_per_clip": round(statistics.mean(sizes), 1),
        "frame_bytes_per_clip": round(statistics.mean(frame_bytes), 1),
        "config": config.name,
    }
