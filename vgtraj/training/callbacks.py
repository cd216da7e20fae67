"""Training-time side jobs: checkpoints, the W&B logger, the real-vs-generated panel, FVD.

All intervals count iterations (``trainer.global_step``, which VideoGAN keeps equal to G steps).
"""

from __future__ import annotations

import csv
import json
import logging
import os
from pathlib import Path

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger
from lightning.pytorch.loggers.csv_logs import ExperimentWriter

from vgtraj.fileio import atomic_path

log = logging.getLogger(__name__)


class IterationCheckpoint(ModelCheckpoint):
    """Keeps ``iter-NNNNNNN.ckpt`` every N iterations and ``last.ckpt``, also when training ends between
    two intervals (max_steps, max_time or Ctrl-C), so ``last.ckpt`` is always the final state."""

    def on_train_end(self, trainer, pl_module):
        if trainer.global_step > 0 and trainer.global_step != self._last_global_step_saved:
            trainer.save_checkpoint(os.path.join(self.dirpath, "last.ckpt"), weights_only=False)


def checkpoint_callback(root: str, every: int) -> ModelCheckpoint:
    """``root/checkpoints/last.ckpt`` always, plus ``iter-NNNNNNN.ckpt`` every ``every`` iterations."""
    return IterationCheckpoint(dirpath=os.path.join(root, "checkpoints"), filename="iter-{step:07d}",
                               every_n_train_steps=max(1, every), save_top_k=-1, save_last=True,
                               auto_insert_metric_name=False)


def wandb_logger(root: str, project: str, name: str | None = None, resume: bool = False):
    """Offline unless the user configured W&B (``WANDB_MODE=online`` or an API key); runs under ``root/wandb``.

    The run id is kept in ``root/wandb/run_id``; a resumed training (``resume``) logs to the same W&B run
    (online it continues the run; offline, ``wandb sync`` of both offline folders lands in one run).
    """
    from lightning.pytorch.loggers import WandbLogger

    mode = os.environ.get("WANDB_MODE", "online" if os.environ.get("WANDB_API_KEY") else "offline")
    id_file = Path(root) / "wandb" / "run_id"
    id_file.parent.mkdir(parents=True, exist_ok=True)
    if resume and id_file.is_file():
        run_id = id_file.read_text().strip()
    else:
        import secrets

        run_id = secrets.token_hex(4)  # W&B run ids: short, lower-case alphanumerics
        id_file.write_text(run_id + "\n")
    return WandbLogger(project=project, name=name, save_dir=root, offline=mode != "online", log_model=False,
                       id=run_id, resume="allow")


class _AppendingWriter(ExperimentWriter):
    """Lightning's CSV writer deletes an existing metrics.csv; this one keeps its rows and columns."""

    def _check_log_dir_exists(self) -> None:
        if os.path.isfile(self.metrics_file_path):
            with open(self.metrics_file_path, newline="") as f:
                self.metrics_keys = sorted(next(csv.reader(f), []))


class _AppendingCSVLogger(CSVLogger):
    @property
    def experiment(self) -> _AppendingWriter:
        if self._experiment is None:
            self._fs.makedirs(self.root_dir, exist_ok=True)
            self._experiment = _AppendingWriter(log_dir=self.log_dir)
        return self._experiment


def csv_logger(root: str) -> CSVLogger:
    """Every logged scalar as ``root/metrics.csv``, readable without W&B; a resumed run appends to it."""
    return _AppendingCSVLogger(save_dir=root, name="", version="")


def panel_frames(real: torch.Tensor, fake: torch.Tensor) -> np.ndarray:
    """Real clips (top row) over generated clips (bottom row) -> uint8 [T, 2H+1, n(W+1)-1, 3]."""
    from vgtraj.training.generate import to_uint8

    rows = []
    for video in (real, fake):
        clips = to_uint8(video)  # [n,T,H,W,3]
        n, t, h, w, _ = clips.shape
        gap = np.full((t, h, 1, 3), 128, np.uint8)
        rows.append(np.concatenate([x for c in clips for x in (c, gap)][:-1], axis=2))
    sep = np.full((rows[0].shape[0], 1, rows[0].shape[2], 3), 128, np.uint8)
    return np.concatenate([rows[0], sep, rows[1]], axis=1)


def save_gif(frames: np.ndarray, path: Path, fps: float, scale: int = 3) -> None:
    from PIL import Image

    images = [Image.fromarray(f).resize((f.shape[1] * scale, f.shape[0] * scale), Image.NEAREST) for f in frames]
    with atomic_path(path, suffix=".gif") as tmp:  # Pillow picks the format from the extension
        images[0].save(tmp, save_all=True, append_images=images[1:], duration=max(20, int(1000 / fps)), loop=0)


class SamplePanel(L.Callback):
    """Every ``every`` iterations: a GIF of real training clips above G_ema clips from fixed noise.

    Written to ``<default_root_dir>/samples/iter-NNNNNNN.gif`` and logged to W&B as a video (a GIF file
    needs no moviepy) plus a still strip of frames.

    Args:
        every: iterations between panels (0 disables); one more is written when training ends.
        num: clips per row.
        frames: frames per clip (default: the training window).
        seed: noise seed of the generated row (fixed, so panels are comparable over training).
    """

    def __init__(self, every: int = 500, num: int = 4, frames: int | None = None, seed: int = 1234):
        self.every, self.num, self.frames, self.seed = every, num, frames, seed

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if self.every > 0 and trainer.global_step % self.every == 0:
            self.write(trainer, pl_module)

    def on_train_end(self, trainer, pl_module):
        if self.every > 0 and trainer.global_step % self.every:  # the final state, unless just written
            self.write(trainer, pl_module)

    def write(self, trainer, pl_module) -> None:
        if not trainer.is_global_zero or pl_module.last_real is None:
            return
        from vgtraj.models.generator import uint8_to_videos
        from vgtraj.training.generate import synthesize

        real = pl_module.last_real[: self.num]
        frames = self.frames or real.shape[2]
        seeds = [self.seed + i for i in range(real.shape[0])]
        fake = synthesize(pl_module.G_ema, seeds, frames, pl_module.device)  # uint8 [n,T,H,W,3]
        fake = uint8_to_videos(fake)
        panel = panel_frames(real[:, :, :frames].cpu(), fake[:, :, : real.shape[2]])
        out = Path(trainer.default_root_dir) / "samples" / f"iter-{trainer.global_step:07d}.gif"
        out.parent.mkdir(parents=True, exist_ok=True)
        fps = float(pl_module.raster.get("fps", 10))
        save_gif(panel, out, fps)
        for logger in trainer.loggers:
            if type(logger).__name__ == "WandbLogger":
                import wandb

                strip = np.concatenate(list(panel[:: max(1, len(panel) // 8)][:8]), axis=1)
                logger.experiment.log({"samples/video": wandb.Video(str(out), format="gif"),
                                       "samples/strip": wandb.Image(strip),
                                       "trainer/global_step": trainer.global_step})


class FVDCallback(L.Callback):
    """FVD16 and FVD at the training clip length, every ``every`` iterations, from G_ema.

    I3D comes from a TorchScript file (``i3d_torchscript.pt``) at ``i3d_path``; without it the callback
    warns once and logs nothing (a Fréchet distance on other features would not be FVD). Real feature
    statistics are cached per (dataset, length, count) under ``<default_root_dir>/fvd_cache``.

    Args:
        i3d_path: path of ``i3d_torchscript.pt`` (cannot be downloaded here; without it no FVD is logged).
        every: iterations between evaluations (0 disables).
        num_clips: real and generated clips per statistic (the usual protocol uses 2,048).
        lengths: clip lengths in frames (default: 16 and the training window).
        batch: clips per generator / I3D batch.
        seed: base seed of the generated clips (the same clips at every evaluation).
    """

    def __init__(self, i3d_path: str | None = None, every: int = 5000, num_clips: int = 256,
                 lengths: list[int] | None = None, batch: int = 8, seed: int = 4321):
        self.i3d_path, self.every, self.num_clips = i3d_path, every, num_clips
        self.lengths, self.batch, self.seed = lengths, batch, seed
        self._i3d = None
        self._disabled = False

    def on_train_start(self, trainer, pl_module):
        if self.every > 0 and trainer.is_global_zero:
            self._detector(pl_module.device)  # say at the start, not hours later, when weights are missing

    def _detector(self, device):
        if self._i3d is None and not self._disabled:
            from vgtraj.errors import VgtrajError
            from vgtraj.metrics.fvd import load_i3d

            if not self.i3d_path or not os.path.isfile(self.i3d_path):
                where = f"no file at {self.i3d_path}" if self.i3d_path else "fvd.i3d_path is not set"
                log.warning("FVD disabled (%s): pass --fvd.i3d_path /path/to/i3d_torchscript.pt to log "
                            "FVD; no FVD will be logged", where)
                self._disabled = True
                return None
            try:
                self._i3d = load_i3d(self.i3d_path, device=device)
            except VgtrajError as exc:
                log.warning("FVD disabled: %s", exc)
                self._disabled = True
        return self._i3d

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if self.every <= 0 or trainer.global_step % self.every or not trainer.is_global_zero:
            return
        detector = self._detector(pl_module.device)
        if detector is None:
            return
        from vgtraj.errors import VgtrajError

        metrics = {}
        for n in self.lengths or sorted({16, int(pl_module.hparams.train_frames)}):
            try:
                metrics[f"fvd/fvd{n}"] = self.fvd(trainer, pl_module, detector, n)
            except VgtrajError as exc:  # e.g. no real clip that long: skip this length, keep training
                log.warning("FVD%d skipped: %s", n, exc)
        if not metrics:
            return
        log.info("iteration %d: %s", trainer.global_step, json.dumps(metrics))
        for logger in trainer.loggers:
            logger.log_metrics(metrics, step=trainer.global_step)

    def fvd(self, trainer, pl_module, detector, length: int) -> float:
        from vgtraj.metrics.fvd import frechet_distance
        from vgtraj.training.generate import clip_seed, synthesize

        real = self._real_stats(trainer, detector, length)
        fake = self._stats(detector, (
            synthesize(pl_module.G_ema, [clip_seed(self.seed, i + j) for j in range(min(self.batch, self.num_clips - i))],
                       length, pl_module.device)
            for i in range(0, self.num_clips, self.batch)))
        return frechet_distance(real.mean, real.cov, fake.mean, fake.cov)

    def _stats(self, detector, batches):
        from vgtraj.metrics.fvd import FeatureStats, i3d_features

        stats = FeatureStats()
        for frames in batches:  # uint8 [B,T,H,W,3]
            stats.append(i3d_features(detector, frames, batch=self.batch, layout="BTHWC"))
        return stats

    def _real_stats(self, trainer, detector, length: int):
        from vgtraj.metrics.fvd import FeatureStats, dataset_fingerprint
        from vgtraj.shards import iter_clips

        shards = trainer.datamodule.shard_paths
        fingerprint = dataset_fingerprint(shards, length=length, num_clips=self.num_clips, i3d=self.i3d_path)
        cache = Path(trainer.default_root_dir) / "fvd_cache" / f"real-{fingerprint}.npz"
        stats = FeatureStats.load_cached(cache, fingerprint)
        if stats is not None:
            return stats

        def batches():  # the first num_clips long-enough clips, first `length` frames of each
            chunk, taken = [], 0
            for clip in iter_clips(shards):
                if taken >= self.num_clips:
                    break
                if clip.num_frames < length:
                    continue
                chunk.append(clip.frames[:length])
                taken += 1
                if len(chunk) == self.batch:
                    yield np.stack(chunk)
                    chunk = []
            if chunk:
                yield np.stack(chunk)

        stats = self._stats(detector, batches())
        stats.save(cache, fingerprint)
        return stats


class DataAudit(L.Callback):
    """Writes ``<out_dir>/rank<R>.json``: the clip keys this rank trained on and checksums of its G and D.

    For checking a distributed setup: ranks must see disjoint clips and end with identical weights.
    """

    def __init__(self, out_dir: str):
        self.out_dir = out_dir
        self.keys: list[str] = []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.keys.extend(batch.get("key", []))

    def on_train_end(self, trainer, pl_module):
        def checksum(module):
            return float(sum(p.detach().double().sum() for p in module.parameters()))

        path = Path(self.out_dir) / f"rank{trainer.global_rank}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"rank": trainer.global_rank, "world": trainer.world_size, "keys": self.keys,
                                    "g_checksum": checksum(pl_module.G), "d_checksum": checksum(pl_module.D),
                                    "iterations": trainer.global_step}))
