"""Generated clips from a checkpoint's G_ema, written as shards in the clip format.

Clip ``i`` of a run with ``--seed K`` draws its noise from its own generator seeded by (K, i), so
a clip does not depend on the batch size or on which other clips were generated with it. Frames come
out of ``Generator.synthesize_chunks`` piece by piece, so a 200-s clip costs bounded GPU memory.
"""

from __future__ import annotations

import json
import os
import re
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from vgtraj.errors import InputError, VgtrajError
from vgtraj.models.generator import videos_to_uint8
from vgtraj.models.layered import DECODES
from vgtraj.shards import Clip, write_shard
from vgtraj.training.datamodule import RASTER_KEYS
from vgtraj.training.module import DEFAULT_RASTER, build_generator


def pick_device(device: str = "auto") -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def load_checkpoint(path: str | os.PathLike) -> dict:
    """A Lightning checkpoint written by ``vgtraj train`` (tensors and plain containers only)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such checkpoint (train one with `vgtraj train`, it writes checkpoints/last.ckpt)")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for truncated / foreign files
        text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))  # torch's message is long, with terminal escapes
        refused = re.search(r"GLOBAL (\S+)", text)  # weights_only's refusal, named
        lines = [line.strip() for line in text.splitlines() if line.strip()] or [type(exc).__name__]
        detail = (f"refused global {refused.group(1)} (not a tensor or plain container)" if refused
                  else next((line for line in lines if line.startswith("Unsupported")), lines[0]))
        raise InputError(path, f"not a readable checkpoint: {detail[:300]}") from None
    state = ckpt.get("state_dict") if isinstance(ckpt, dict) else None
    if (not isinstance(state, dict) or not isinstance(ckpt.get("hyper_parameters"), dict)
            or not any(isinstance(k, str) and k.startswith("G_ema.") for k in state)):
        raise InputError(path, "checkpoint holds no vgtraj VideoGAN (no G_ema weights / hyper-parameters)")
    return ckpt


def fitting_weights(path, ckpt: dict, prefix: str, build, what: str) -> dict:
    """The checkpoint's weights under ``prefix`` (prefix removed), once they fit the module ``build()``
    makes. The module's hyper-parameters come from the file too, so it is built on the meta device (no
    memory) and compared with the stored shapes before anything is allocated: a small file cannot ask
    for a huge model."""
    state = {k[len(prefix):]: v for k, v in ckpt["state_dict"].items() if isinstance(k, str) and k.startswith(prefix)}
    try:
        with torch.device("meta"):
            wanted = {k: tuple(v.shape) for k, v in build().state_dict().items()}
    except (TypeError, KeyError, ValueError, AttributeError, RuntimeError, VgtrajError) as exc:
        # VgtrajError: a constructor's own check (an unknown synthesis or norm) is still the file's fault
        raise InputError(path, f"hyper-parameters do not describe a vgtraj {what}: {exc}") from None
    stored = {k: tuple(v.shape) for k, v in state.items() if isinstance(v, torch.Tensor)}
    if stored != wanted:
        odd = sorted(set(stored.items()) ^ set(wanted.items()))[:3]
        raise InputError(path, f"{prefix.rstrip('.')} weights do not fit the {what} its hyper-parameters describe "
                               f"(e.g. {odd})")
    return state


def generator_from_checkpoint(path, device: torch.device, ckpt: dict | None = None,
                              decode: str | None = None) -> tuple[torch.nn.Module, dict, dict]:
    """(G_ema in eval mode on ``device``, the model hyper-parameters, checkpoint info). ``ckpt``: the
    file already read by :func:`load_checkpoint`, when the caller needs more of it. ``decode`` ('soft'
    or 'argmax'): how the layered head paints the samples, in place of the checkpoint's
    ``generator.head_decode``."""
    ckpt = load_checkpoint(path) if ckpt is None else ckpt
    hparams = dict(ckpt["hyper_parameters"])
    if decode is not None:
        if decode not in DECODES:
            raise VgtrajError(f"--decode must be one of {', '.join(DECODES)}, got {decode!r}")
        generator = hparams.get("generator")
        if isinstance(generator, dict) and generator.get("head") == "layered":
            hparams["generator"] = {**generator, "head_decode": decode}
        elif decode == "argmax":  # soft is what every other head draws anyway
            raise VgtrajError(f"{path}: --decode argmax needs a generator with the layered head "
                              f"(generator.head layered); this one has the RGB head")
    try:
        info = {"iteration": int(ckpt.get("global_step", 0)), "epoch": int(ckpt.get("epoch", 0))}
    except (TypeError, ValueError) as exc:
        raise InputError(path, f"hyper-parameters do not describe a vgtraj generator: {exc}") from None
    state = fitting_weights(path, ckpt, "G_ema.", lambda: build_generator(hparams), "generator")
    G = build_generator(hparams)
    G.load_state_dict(state)
    return G.eval().requires_grad_(False).to(device), hparams, info


def clip_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def to_uint8(video: torch.Tensor) -> np.ndarray:
    """[B,3,T,H,W] in [-1,1] -> uint8 [B,T,H,W,3] (round, clip)."""
    return videos_to_uint8(video).permute(0, 2, 3, 4, 1).cpu().numpy()


@torch.no_grad()
def synthesize(G, seeds: list[int], num_frames: int, device: torch.device, chunk_frames: int = 256,
               precision: str = "32") -> np.ndarray:
    """uint8 RGB clips [len(seeds), T, H, W, 3], one noise generator per seed, in bounded memory."""
    z = torch.cat([G.make_noise(1, num_frames, generator=torch.Generator(device=device).manual_seed(s), device=device)
                   for s in seeds])
    out = None
    t = 0
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision.startswith("bf16")):
        for piece in G.synthesize_chunks(z, chunk_frames):
            frames = to_uint8(piece)
            if out is None:
                out = np.empty((len(seeds), num_frames, *frames.shape[2:]), np.uint8)
            out[:, t:t + frames.shape[1]] = frames
            t += frames.shape[1]
    if out is None or t != num_frames:
        raise VgtrajError(f"generator produced {t} frames, {num_frames} were asked for")
    return out


def clip_meta(hparams: dict, key: str, num_frames: int, seed: int, base_seed: int, index: int, ckpt: str,
              info: dict) -> dict:
    """The clip contract's meta for a generated clip: raster parameters of the training data + provenance."""
    raster = {**DEFAULT_RASTER, **(hparams.get("raster") or {})}
    meta = {k: raster[k] for k in RASTER_KEYS if k in raster and k != "source"}
    meta.update(clip_id=key, source="generated", scenario_id=key, num_frames=num_frames, window_start=0,
                whole_scene=False, turning=None, seed=seed, agent_colors={}, trained_on=raster.get("source"),
                generator={"ckpt": str(Path(ckpt).resolve()), "seed": seed, "base_seed": base_seed,
                           "index": index, "iteration": info.get("iteration")})
    return meta


def generate_shards(ckpt: str, num: int, seconds: float, out: str, seed: int = 0, batch: int = 8,
                    per_shard: int = 64, device: str = "auto", chunk_frames: int = 256, precision: str = "32",
                    progress: bool = True, decode: str | None = None) -> list[str]:
    """Write ``num`` clips of ``seconds`` each to ``out/gen-NNNNNN.tar``; returns the shard paths.
    ``decode``: as :func:`generator_from_checkpoint`'s (None: the checkpoint's own)."""
    from tqdm import tqdm

    if num <= 0 or seconds <= 0 or batch <= 0 or per_shard <= 0:
        raise VgtrajError("--num, --seconds, --batch and --per-shard must be positive")
    dev = pick_device(device)
    G, hparams, info = generator_from_checkpoint(ckpt, dev, decode=decode)
    fps = float((hparams.get("raster") or {}).get("fps", DEFAULT_RASTER["fps"]))
    num_frames = max(1, round(seconds * fps))
    out_dir = Path(out)
    stale = sorted(out_dir.glob("gen-*.tar")) if out_dir.exists() else []
    if stale:
        raise VgtrajError(f"{out_dir} already holds {len(stale)} generated shard(s); choose an empty --out folder")
    paths = []
    bar = tqdm(total=num, desc="generate", unit="clip", disable=not progress)

    def clips_of_shard(first: int, last: int):
        for start in range(first, last, batch):
            indices = list(range(start, min(start + batch, last)))
            seeds = [clip_seed(seed, i) for i in indices]
            frames = synthesize(G, seeds, num_frames, dev, chunk_frames, precision)
            for i, s, f in zip(indices, seeds, frames):
                key = f"gen{seed:04d}_{i:06d}"
                yield Clip(key=key, frames=f, meta=clip_meta(hparams, key, num_frames, s, seed, i, ckpt, info))
                bar.update(1)

    for shard_index, first in enumerate(range(0, num, per_shard)):
        path = out_dir / f"gen-{shard_index:06d}.tar"
        write_shard(path, clips_of_shard(first, min(first + per_shard, num)))
        paths.append(str(path))
    bar.close()
    return paths


def bench_generate(G, fps: float, seconds: float, runs: int, batch: int, device: torch.device,
                   precision: str = "32", chunk_frames: int = 256) -> dict:
    """Median wall time of generating ``batch`` clips of ``seconds`` (after one warm-up run)."""
    num_frames = max(1, round(seconds * fps))
    times = []
    for run in range(runs + 1):
        if device.type == "cuda":
            torch.cuda.synchronize()
        start = time.perf_counter()
        synthesize(G, [run * batch + i for i in range(batch)], num_frames, device, chunk_frames, precision)
        if device.type == "cuda":
            torch.cuda.synchronize()
        if run:  # run 0 warms up kernels / allocator
            times.append((time.perf_counter() - start) * 1000.0 / batch)
    return {"ms_per_clip": round(statistics.median(times), 3), "ms_per_clip_runs": [round(t, 3) for t in times],
            "frames": num_frames, "seconds": seconds, "fps": fps, "batch": batch, "device": str(device),
            "device_name": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
            "precision": precision, "params": sum(p.numel() for p in G.parameters())}


def dump(result: dict) -> str:
    return json.dumps(result, sort_keys=True)
