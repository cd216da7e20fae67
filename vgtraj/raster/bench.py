"""`vgtraj bench raster`: frames/s of the whole dataset build, of rendering alone, and of a naive renderer.

* ``build_frames_per_s``: what a user runs, `vgtraj rasterize` in one process (``build_dataset`` with one
  worker into a fresh folder): scene reading and planning, turn balancing, rendering, colouring, PNG and
  truth encoding, shard writing, manifest and data card. Frames counted are the clips written.
* ``render_frames_per_s``: ``SceneRenderer.render`` over every natural window (scene loading not timed,
  per-scene setup is). A rendered clip holds palette labels; its RGB frames are made only when asked
  for (``Clip.frames``), which the build never does, so that lookup is not timed.
* ``naive_frames_per_s``: :func:`naive_render`, the renderer one writes first with OpenCV (every lane,
  box and light drawn into a fresh image per frame), on the first clip of each scene.

Scenes: ``--scenes``, else the real scenes in ``$VGTRAJ_REAL_DATA``, else a few cached SUMO scenes.
Medians of ``runs`` runs after one warm-up, by wall clock and by CPU time (``time.process_time``): on a
shared machine the wall clock mostly measures the neighbours.
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from vgtraj.errors import VgtrajError
from vgtraj.raster.config import RasterConfig

SUMO_CACHE = Path.home() / ".cache" / "vgtraj" / "bench_sumo"
NAIVE_MAX_FRAMES = 600  # the naive renderer is slow: time at most this many frames


def default_scenes() -> tuple[list[Path], str]:
    """(scene files, where they come from): ``$VGTRAJ_REAL_DATA`` if set, else SUMO scenes simulated once."""
    real = os.environ.get("VGTRAJ_REAL_DATA")
    if real and Path(real).is_dir():
        from vgtraj.sources.detect import expand_paths

        found = [Path(p) for p, _ in expand_paths([real])]
        if found:
            return found, f"real ({real})"
    found = sorted(p for p in SUMO_CACHE.glob("*.pkl") if not p.name.startswith("dataset_"))
    if not found:
        try:
            from vgtraj.sources.sumo import generate_scenes
        except ImportError as exc:
            raise VgtrajError(f"bench raster needs SUMO for its default scenes ({exc}); pass --scenes PATH") from None
        found = generate_scenes(SUMO_CACHE, networks=2, scenes_per_network=2, seconds=20.0, seed=0)
    return found, f"simulated ({SUMO_CACHE})"


def bench_raster(config: RasterConfig, scenes=None, runs: int = 5, codecs: bool = False) -> dict:
    import cv2

    from vgtraj.raster.build import build_dataset
    from vgtraj.raster.render import SceneRenderer
    from vgtraj.raster.resample import ego_track, resample
    from vgtraj.raster.windows import cut_windows
    from vgtraj.shards.writer import clip_to_sample
    from vgtraj.sources import iter_scenarios

    cv2.setNumThreads(1)
    paths, origin = ([Path(p) for p in scenes], "given") if scenes else default_scenes()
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

    def render_all():
        out = []
        for sc, windows in jobs:
            renderer = SceneRenderer(sc, config)
            out += [renderer.render(x.start, x.num_frames, seed=x.start) for x in windows]
        return out

    render_wall, render_cpu, last = _timed(render_all, runs)
    samples = [clip_to_sample(c) for c in last]
    encode_wall, encode_cpu, _ = _timed(lambda: [clip_to_sample(c) for c in last], runs)

    work = Path(tempfile.mkdtemp(prefix="vgtraj-bench-"))
    built = {}

    def build():
        out = work / f"run{len(built)}"
        built["manifest"] = build_dataset(paths, out, config, workers=1, progress=False)
        built[out] = True
        shutil.rmtree(out)

    try:
        build_wall, build_cpu, _ = _timed(build, runs)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    counts = built["manifest"]["counts"]
    build_frames = counts["frames"]

    naive = [(sc, w[0]) for sc, w in jobs if w]
    naive_frames = 0
    naive_jobs = []
    for sc, w in naive:
        take = min(w.num_frames, NAIVE_MAX_FRAMES - naive_frames)
        if take > 0:
            naive_jobs.append((sc, w.start, take))
            naive_frames += take
    naive_wall, naive_cpu, _ = _timed(lambda: [naive_render(sc, config, s, t) for sc, s, t in naive_jobs],
                                      max(1, min(runs, 3)))
    build_fps, naive_fps = build_frames / statistics.median(build_wall), naive_frames / statistics.median(naive_wall)
    frame_bytes = [len(next(v for k, v in s.items() if k.startswith("frames."))) for s in samples]
    return {
        "build_frames_per_s": round(build_fps, 1),
        "build_frames_per_cpu_s": round(build_frames / statistics.median(build_cpu), 1),
        "render_frames_per_s": round(n_frames / statistics.median(render_wall), 1),
        "render_frames_per_cpu_s": round(n_frames / statistics.median(render_cpu), 1),
        "encode_frames_per_cpu_s": round(n_frames / statistics.median(encode_cpu), 1),
        "naive_frames_per_s": round(naive_fps, 1),
        "naive_frames_per_cpu_s": round(naive_frames / statistics.median(naive_cpu), 1),
        "build_vs_naive": round(build_fps / naive_fps, 1),
        "build_vs_naive_cpu": round((build_frames / statistics.median(build_cpu))
                                    / (naive_frames / statistics.median(naive_cpu)), 1),
        "build_frames_per_s_best": round(build_frames / min(build_wall), 1),
        "frames_per_s": round(n_frames / statistics.median(render_wall), 1),  # = render_frames_per_s (older name)
        "clips_per_s": round(n_clips / statistics.median(render_wall), 2),
        "build_clips": counts["clips"],
        "build_frames": build_frames,
        "build_repeats": counts["repeats"],
        "height": config.height,
        "width": config.width,
        "scenes": len(scenarios),
        "scenes_from": origin,
        "clips": n_clips,
        "frames": n_frames,
        "naive_frames": naive_frames,
        "runs": len(build_wall),
        "agents_per_frame": round(sum(int((~c.truth["agent_is_ego"]).sum()) for c in last) / max(1, n_frames), 2),
        "lanes_per_scene": round(sum(len(sc.lanes) for sc in scenarios) / len(scenarios), 1),
        "bytes_per_clip": round(statistics.mean(sum(len(v) for k, v in s.items() if not k.startswith("__"))
                                                for s in samples), 1),
        "frame_bytes_per_clip": round(statistics.mean(frame_bytes), 1),
        "config": config.name,
        "load_average": [round(v, 2) for v in os.getloadavg()],  # 1/5/15 min: how shared the machine was
        **({"codecs": compare_codecs(last, runs)} if codecs else {}),
    }


def compare_codecs(clips: list, runs: int = 5) -> dict:
    """Speed (frames per CPU-second, median) and size (bytes per clip) of lossless frame encodings that any
    PNG reader decodes, on rendered clips; each is checked to decode to the clip's exact frames."""
    import io
    import zlib

    import cv2
    from isal import isal_zlib
    from PIL import Image

    from vgtraj.shards.codec import isal_level1, paletted_png

    def pil(level):
        def encode(labels, palette, _):
            image = Image.fromarray(labels, "P")
            image.putpalette(np.asarray(palette, np.uint8)[: int(labels.max()) + 1].ravel().tolist())
            buf = io.BytesIO()
            image.save(buf, "PNG", compress_level=level)
            return buf.getvalue()
        return encode

    def rgb_opencv(level):
        def encode(labels, palette, bgr):
            return cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, level])[1].tobytes()
        return encode

    choices = {
        "paletted, ISA-L level 1 (used)": lambda lab, pal, _: paletted_png(lab, pal, isal_level1),
        "paletted, ISA-L level 3": lambda lab, pal, _: paletted_png(lab, pal, lambda b: isal_zlib.compress(b, 3)),
        "paletted, zlib level 1": lambda lab, pal, _: paletted_png(lab, pal, lambda b: zlib.compress(b, 1)),
        "paletted, zlib level 6": lambda lab, pal, _: paletted_png(lab, pal, lambda b: zlib.compress(b, 6)),
        "paletted, PIL level 6 (before, less its colour search)": pil(6),
        "paletted, PIL level 1": pil(1),
        "RGB, OpenCV level 1": rgb_opencv(1),
    }
    inputs = [(c.indexed[0].reshape(-1, c.width), c.indexed[1],
               np.ascontiguousarray(c.frames.reshape(-1, c.width, 3)[..., ::-1]), c) for c in clips if c.indexed]
    frames = sum(c.num_frames for *_, c in inputs)
    out = {}
    for name, encode in choices.items():
        _, cpu, data = _timed(lambda enc=encode: [enc(lab, pal, bgr) for lab, pal, bgr, _ in inputs], runs)
        for blob, (*_, clip) in zip(data, inputs):
            back = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
            if not np.array_equal(back.reshape(clip.frames.shape), clip.frames):
                raise VgtrajError(f"codec {name!r} is not lossless")
        out[name] = {"frames_per_cpu_s": round(frames / statistics.median(cpu), 1),
                     "bytes_per_clip": round(statistics.mean(len(b) for b in data), 1)}
    return out


def _timed(fn, runs: int):
    """(wall seconds per run, CPU seconds per run, last result) of ``runs`` runs after one warm-up."""
    result = fn()
    wall, cpu = [], []
    for _ in range(max(1, runs)):
        w0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return wall, cpu, result


def naive_render(scenario, config: RasterConfig, start: int, num_frames: int) -> np.ndarray:
    """The straightforward OpenCV renderer, as a yardstick: per frame a fresh RGB image, every lane polyline
    transformed and drawn, every valid box filled with ``cv2.fillPoly``, every light a ``cv2.circle``.
    Same geometry conventions as ``SceneRenderer`` (not its exact pixel rules); uint8 [T,H,W,3]."""
    import cv2

    from vgtraj.raster.resample import ego_track, resample

    sc = resample(scenario, config.fps)
    ex, ey, eh, _ = ego_track(sc)
    h, w, pal = config.height, config.width, config.palette
    thickness = max(1, int(round(config.lane_width_m * min(config.ppm_along, config.ppm_across))))
    radius = max(1, int(round(config.light_diameter_m / 2 * min(config.ppm_along, config.ppm_across))))
    light_colour = {1: pal["red"], 2: pal["yellow"], 3: pal["green"]}
    out = np.empty((num_frames, h, w, 3), np.uint8)

    def to_px(px, py, f):
        c, s = np.cos(eh[f]), np.sin(eh[f])
        dx, dy = px - ex[f], py - ey[f]
        xe, ye = c * dx + s * dy, -s * dx + c * dy
        return np.stack([w / 2 - ye * config.ppm_across, h / 2 - xe * config.ppm_along], -1)

    for k, f in enumerate(range(start, start + num_frames)):
        img = np.empty((h, w, 3), np.uint8)
        img[:] = pal["background"]
        for lane in scenario.lanes:
            pts = to_px(lane[:, 0], lane[:, 1], f)
            cv2.polylines(img, [np.rint(pts).astype(np.int32)], False, pal["lane"], thickness)
        for a in range(sc.num_agents):
            if not sc.valid[a, f] and a != sc.ego:
                continue
            c, s = np.cos(sc.heading[a, f]), np.sin(sc.heading[a, f])
            hl, hw = sc.length[a, f] / 2, sc.width[a, f] / 2
            cx = sc.x[a, f] + np.array([hl, hl, -hl, -hl]) * c - np.array([hw, -hw, -hw, hw]) * s
            cy = sc.y[a, f] + np.array([hl, hl, -hl, -hl]) * s + np.array([hw, -hw, -hw, hw]) * c
            colour = pal["ego"] if a == sc.ego else (128, 64, 192)
            cv2.fillPoly(img, [np.rint(to_px(cx, cy, f)).astype(np.int32)], colour)
        for li in range(sc.num_lights):
            state = int(sc.lights_state[li, f])
            if state in light_colour:
                col, row = to_px(sc.lights_pos[li, 0], sc.lights_pos[li, 1], f)
                cv2.circle(img, (int(round(col)), int(round(row))), radius, light_colour[state], -1)
        out[k] = img
    return out
