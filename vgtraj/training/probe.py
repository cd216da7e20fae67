"""The learnability probe (`vgtraj bench learn`): does the GAN learn traffic at all, on this machine?

Toy traffic (``vgtraj.sources.toy``: straight lanes, the ego in a lane, one to three cars at their own
speeds) is rendered through the project's own rasterizer into ordinary shards, ``vgtraj train`` trains
the ``probe`` preset on them (the same LightningCLI, ``VideoGAN`` and data module as any run), G_ema
samples are written by ``vgtraj generate``'s code, and both sets are read by the structural measures
of ``vgtraj.metrics.structure``. The verdict compares the samples with the real clips and with the
samples of the untrained generator, so "it learnt" is a measured statement, not a look at a GIF.

The budget is iterations (``--iterations``), so the result is the same on any machine; ``--minutes``
adds a wall-clock cap for interactive use.
"""

from __future__ import annotations

import itertools
import json
import logging
import time
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

# A sample set "shows traffic" when, against the real toy clips: the ego is drawn in at least half as
# many frames, lanes cover at least half the share on a canvas at least half as often background-white
# (a pale-grey canvas is not a lane), agents per frame are within a factor of two, the samples differ
# from each other at least half as much as real clips do (no collapse to one), and the share of pixels
# that visibly change from one frame to the next is within a factor of two of the real clips' (frozen
# samples score 0, flickering ones several times the real figure; a low shimmer of the whole canvas
# does not count as motion, see ``temporal_change``).
CHECKS = {"ego_present": 0.5, "lane_share": 0.5, "background_share": 0.5, "agents_per_frame": 0.5,
          "diversity": 0.5, "temporal_change": 0.5}
TWO_SIDED = frozenset({"agents_per_frame", "temporal_change"})  # also fail above 1 / floor


def build_toy_shards(out: Path, raster: str, clips: int, frames: int, seed: int, per_shard: int = 64) -> dict:
    """Toy clips through the rasterizer into ``out/toy-NNNN.tar``; returns their raster meta.

    Complete shards are kept, so a rerun with the same arguments writes nothing.
    """
    from vgtraj.raster.config import load_raster_config
    from vgtraj.shards import write_shard
    from vgtraj.sources.toy import toy_clips

    cfg = load_raster_config(raster)
    out.mkdir(parents=True, exist_ok=True)
    stamp = out / "toy.json"
    params = {"raster": cfg.to_dict(), "clips": clips, "frames": frames, "seed": seed, "per_shard": per_shard}
    if not (stamp.is_file() and json.loads(stamp.read_text()) == params):
        for old in out.glob("toy-*.tar"):
            old.unlink()
        rendered = toy_clips(clips, cfg, frames, seed=seed)
        for k in range(0, clips, per_shard):
            write_shard(out / f"toy-{k // per_shard:04d}.tar", rendered[k:k + per_shard])
        stamp.write_text(json.dumps(params))
    return {"height": cfg.height, "width": cfg.width, "ppm_along": cfg.ppm_along, "ppm_across": cfg.ppm_across,
            "fps": cfg.fps, "palette": cfg.palette}


def first_clips(shards, limit: int, min_frames: int = 0) -> list:
    """The first ``limit`` clips of ``shards`` that have at least ``min_frames`` frames."""
    from vgtraj.shards import iter_clips

    return list(itertools.islice((c for c in iter_clips(shards) if c.num_frames >= min_frames), limit))


def read_clips(shards, limit: int) -> np.ndarray:
    return np.stack([c.frames for c in first_clips(shards, limit)])


def verdict(real: dict, generated: dict) -> dict:
    """Each check as ``generated / real`` (``diversity`` is already relative) and whether it passes."""
    out = {}
    for key, floor in CHECKS.items():
        if key == "diversity":
            ratio = generated.get("diversity")
        else:
            ratio = generated[key] / real[key] if real[key] else None
        ok = ratio is not None and ratio >= floor and (key not in TWO_SIDED or ratio <= 1 / floor)
        out[key] = {"ratio": None if ratio is None else round(float(ratio), 3), "passes": bool(ok)}
    return out


def _rounded(stats: dict) -> dict:
    return {k: round(float(v), 4) if isinstance(v, float) else v for k, v in stats.items()}


def untrained_samples(preset: str, shards: Path, num: int, seed: int) -> np.ndarray:
    """G_ema samples of the preset's generator at initialisation (as `vgtraj train` seeds it)."""
    import lightning as L
    import torch
    import yaml

    from vgtraj.presets import preset_file
    from vgtraj.shards import expand_shards
    from vgtraj.training.datamodule import read_raster_meta
    from vgtraj.training.generate import clip_seed, synthesize
    from vgtraj.training.module import VideoGAN

    cfg = yaml.safe_load(preset_file("train", preset).read_text())
    model_args = dict(cfg.get("model") or {})
    frames = int(cfg["data"]["clip_frames"])
    model_args.update(raster=read_raster_meta(expand_shards(shards)), train_frames=frames)
    L.seed_everything(int(cfg.get("seed_everything", 0)), verbose=False)
    model = VideoGAN(**model_args)
    return synthesize(model.G_ema, [clip_seed(seed, i) for i in range(num)], frames, torch.device("cpu"))


def run_probe(out: str | Path, iterations: int | None = None, minutes: float | None = None,
              preset: str = "probe", raster: str = "cpu", clips: int = 8192, samples: int = 64, seed: int = 0,
              extra: list[str] | None = None) -> dict:
    """Build the toy set, train, sample, read; returns the JSON record (also written to out/learn.json)."""
    import yaml

    from vgtraj.metrics.structure import structural_stats
    from vgtraj.presets import preset_file
    from vgtraj.training.cli import run_train
    from vgtraj.training.generate import generate_shards

    out = Path(out)
    cfg = yaml.safe_load(preset_file("train", preset).read_text())
    frames = int(cfg["data"]["clip_frames"])
    started = time.perf_counter()
    meta = build_toy_shards(out / "real", raster, clips, frames, seed)
    argv = ["--config", preset, "--data.shards", str(out / "real"), "--trainer.default_root_dir", str(out / "train")]
    if iterations is not None:
        argv += ["--trainer.max_steps", str(iterations)]
    if minutes is not None:
        total = int(round(minutes * 60))
        argv += ["--trainer.max_time", f"00:{total // 3600:02d}:{total // 60 % 60:02d}:{total % 60:02d}"]
    ckpt = out / "train" / "checkpoints" / "last.ckpt"
    if ckpt.is_file():
        argv += ["--ckpt_path", str(ckpt)]
    train_started = time.perf_counter()
    run_train(argv + list(extra or []))
    train_seconds = time.perf_counter() - train_started

    from vgtraj.training.generate import load_checkpoint

    done = int(load_checkpoint(ckpt).get("global_step", 0))
    gen_dir = out / "generated"
    for old in gen_dir.glob("gen-*.tar") if gen_dir.exists() else []:
        old.unlink()
    fps = float(meta.get("fps", 10.0))
    generate_shards(str(ckpt), samples, frames / fps, str(gen_dir), seed=seed + 1, device="cpu", progress=False)

    real_stats = structural_stats(read_clips(out / "real", samples), meta)
    gen_stats = structural_stats(read_clips(gen_dir, samples), meta, reference=real_stats)
    init_stats = structural_stats(untrained_samples(preset, out / "real", samples, seed + 1), meta,
                                  reference=real_stats)
    real_stats["diversity"] = 1.0
    checks = verdict(real_stats, gen_stats)
    result = {
        "iterations": done, "seconds": round(time.perf_counter() - started, 1),
        "train_seconds": round(train_seconds, 1), "preset": preset, "raster": raster,
        "frame": [int(meta["height"]), int(meta["width"]), frames], "toy_clips": clips,
        "real": _rounded(real_stats), "generated": _rounded(gen_stats), "initial": _rounded(init_stats),
        "checks": checks, "learns_traffic": all(c["passes"] for c in checks.values()),
        "out": str(out),
    }
    (out / "learn.json").write_text(json.dumps(result, indent=1, sort_keys=True))
    return result
