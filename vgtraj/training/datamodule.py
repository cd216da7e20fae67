"""Training clips from WebDataset shards, correct under DDP and resumable.

Each (rank, worker) stream is a pure function of the seed and of how many batches were consumed:
shards are split by rank then by worker (as ``wds.split_by_node`` / ``wds.split_by_worker``), shuffled
per pass with a seeded RNG *after* the split, samples go through a seeded shuffle buffer, and each
random temporal crop is drawn from an RNG keyed by the sample's position in the stream. Resuming
therefore skips exactly the samples the interrupted run consumed (counted from the checkpoint's
iteration, without decoding them) and continues with the same crops it would have seen.

The stream is endless; training length is ``trainer.max_steps``. Clips shorter than the training
window (and unreadable clips) are skipped and counted; the count travels with each batch
(``batch["skipped"]``) so the module can log it across worker processes and ranks.

With ``agent_negatives`` the workers also paint the agents out of every window
(``vgtraj.training.separability.window_negatives``) and the batch carries the erased copies of the windows
that had agents, ``batch["negatives"]``: made beside the training step, not in it, and compacted on the
host, so the step never waits for the device to say how many there are.
"""

from __future__ import annotations

import itertools
import logging
import random
from collections.abc import Iterator

import lightning as L
import numpy as np
import torch
import webdataset as wds
from torch.utils.data import DataLoader, IterableDataset

from vgtraj.errors import InputError, VgtrajError
from vgtraj.models.generator import uint8_to_pixels
from vgtraj.shards import decode_sample, expand_shards, iter_clips
from vgtraj.shards.reader import sample_meta
from vgtraj.training.separability import gather_negatives, require_palette, window_negatives

log = logging.getLogger(__name__)

# meta keys copied into the model (and from there into generated clips)
RASTER_KEYS = ("height", "width", "fps", "ppm_along", "ppm_across", "palette", "source")


def read_raster_meta(shards: list[str]) -> dict:
    """Raster parameters from the first clip of the first shard (all clips of a dataset share them)."""
    first = next(iter_clips(shards[0], with_frames=False), None)
    if first is None:
        raise InputError(shards[0], "shard holds no clips")
    missing = [k for k in ("height", "width", "fps") if k not in first.meta]
    if missing:
        raise InputError(shards[0], f"clip meta lacks {missing}; was it written by `vgtraj rasterize`?", first.key)
    return {k: first.meta[k] for k in RASTER_KEYS if k in first.meta}


def batches_for_worker(batches: int, worker: int, num_workers: int) -> int:
    """How many of the first ``batches`` batches came from ``worker`` (DataLoader round-robins them)."""
    return len(range(worker, batches, max(num_workers, 1)))


class ClipStream(IterableDataset):
    """Endless stream of uint8 clip windows ``[3, T, H, W]`` for the current rank and worker."""

    def __init__(self, shards: list[str], clip_frames: int, raster: dict, batch_size: int, seed: int = 0,
                 shuffle_buffer: int = 64, resampled: bool = False, skip_batches: int = 0,
                 rank: int | None = None, world_size: int | None = None, agent_negatives: bool = False,
                 agent_specks: int = 0):
        super().__init__()
        # Rank and world size are captured in the training process: DataLoader workers may not see the
        # process group. None = ask WebDataset (env RANK/WORLD_SIZE or torch.distributed).
        self.rank, self.world_size = rank, world_size
        self.shards, self.clip_frames, self.raster = shards, clip_frames, raster
        self.batch_size, self.seed, self.shuffle_buffer = batch_size, seed, shuffle_buffer
        self.resampled, self.skip_batches = resampled, skip_batches
        self.agent_negatives, self.agent_specks = agent_negatives, agent_specks

    def _passes(self, rank: int, worker: int, num_workers: int) -> Iterator[list[str]]:
        """Shard lists for this rank/worker, one per pass, reshuffled per pass with a seeded RNG."""
        if self.resampled:  # draws with replacement: never runs dry, ranks may overlap
            rng = random.Random(f"{self.seed}/{rank}/{worker}/resampled")
            while True:
                yield [rng.choice(self.shards) for _ in self.shards]
        world = self._node_info()[1]
        # as wds.split_by_node then wds.split_by_worker, with explicit ids (rotated worker id, see __iter__)
        mine = self.shards[rank::world][worker::num_workers]
        if not mine:
            raise VgtrajError(
                f"{len(self.shards)} shards cannot be split over {world} rank(s) x {num_workers} worker(s): "
                "write more shards, lower data.num_workers, or set data.resampled=true")
        for epoch in itertools.count():
            order = list(mine)
            random.Random(f"{self.seed}/{rank}/{worker}/{epoch}").shuffle(order)
            yield order

    def _long_samples(self, rank: int, worker: int, num_workers: int) -> Iterator[dict]:
        """Raw samples long enough for a window; each carries how many were skipped before it."""
        skipped = 0
        for order in self._passes(rank, worker, num_workers):
            accepted = 0
            for sample in wds.tarfile_to_samples(handler=wds.warn_and_continue)({"url": u} for u in order):
                if self._long_enough(sample):
                    sample["__skipped__"], skipped = skipped, 0
                    accepted += 1
                    yield sample
                else:
                    skipped += 1
            if not accepted:
                raise VgtrajError(f"no readable clip in {order[0]} ... ({len(order)} shard(s)) has "
                                  f"{self.clip_frames} frames (data.clip_frames): use shorter windows or longer clips")

    def _node_info(self) -> tuple[int, int]:
        if self.rank is not None and self.world_size is not None:
            return self.rank, self.world_size
        rank, world, _, _ = wds.utils.pytorch_worker_info()
        return rank, world

    def __iter__(self):
        rank, _ = self._node_info()
        info = torch.utils.data.get_worker_info()
        loader_worker, num_workers = (info.id, info.num_workers) if info is not None else (0, 1)
        # A fresh DataLoader starts its round-robin at worker 0; after k consumed batches the next batch
        # belongs to stream k % W, so each worker takes over the stream whose turn it now is.
        worker = (loader_worker + self.skip_batches) % num_workers
        samples = wds.shuffle(self.shuffle_buffer, initial=self.shuffle_buffer,
                              rng=random.Random(f"{self.seed}/{rank}/{worker}/samples"))(
            self._long_samples(rank, worker, num_workers))
        to_skip = self.batch_size * batches_for_worker(self.skip_batches, worker, num_workers)
        skipped = 0
        for index, sample in enumerate(samples):
            skipped += sample["__skipped__"]
            if index < to_skip:  # resume: already consumed by the interrupted run
                continue
            try:
                clip = decode_sample(sample, with_truth=False)
            except InputError as exc:
                log.warning("skipping unreadable clip: %s", exc)
                skipped += 1
                continue
            if (clip.height, clip.width) != (self.raster["height"], self.raster["width"]):
                raise InputError(sample.get("__url__", "?"), f"clip is {clip.height}x{clip.width}, the dataset "
                                 f"is {self.raster['height']}x{self.raster['width']}: mixed raster scales",
                                 clip.key)
            rng = np.random.default_rng([self.seed, rank, worker, index])
            start = int(rng.integers(0, clip.num_frames - self.clip_frames + 1))
            window = clip.frames[start:start + self.clip_frames]  # [T,H,W,3]
            video = torch.from_numpy(np.ascontiguousarray(window)).permute(3, 0, 1, 2)  # [3,T,H,W]
            out = {"video": video, "skipped": skipped, "key": clip.key}
            if self.agent_negatives:
                out.update(window_negatives(window, self.raster["palette"], self.agent_specks))
            yield out
            skipped = 0

    def _long_enough(self, sample: dict) -> bool:
        try:
            return sample_meta(sample)["num_frames"] >= self.clip_frames
        except InputError:
            return False  # unreadable meta: skipped and counted like a short clip


class ShardDataModule(L.LightningDataModule):
    """WebDataset shards -> batches ``{"video": float [B,3,T,H,W] in [-1,1], "skipped": [B], "key"}``.

    Args:
        shards: folder, glob, brace pattern or list of ``.tar`` shards written by ``vgtraj rasterize``.
        clip_frames: training window length (frames); linked into the model's ``train_frames``.
        batch_size: clips per GPU per iteration.
        num_workers: DataLoader workers per rank (shards must be >= ranks x workers unless resampled).
        shuffle_buffer: samples held by the seeded shuffle buffer.
        resampled: draw shards with replacement (never runs dry on uneven shards; ranks may overlap).
        seed: data order seed (independent of the model seed).
        agent_negatives, agent_specks: make ``batch["negatives"]`` (module docstring); `vgtraj train` sets
            them from ``model.agent_negatives`` > 0 and ``model.agent_negative_specks``.
    """

    def __init__(self, shards: str | list[str] = "runs/demo/shards", clip_frames: int = 128, batch_size: int = 2,
                 num_workers: int = 2, shuffle_buffer: int = 64, resampled: bool = False, seed: int = 0,
                 agent_negatives: bool = False, agent_specks: int = 0):
        super().__init__()
        self.shard_paths = expand_shards(shards)
        self.raster = read_raster_meta(self.shard_paths)
        if agent_negatives:
            require_palette(self.raster, self.shard_paths[0])
        self.agent_negatives, self.agent_specks = agent_negatives, agent_specks
        self.clip_frames, self.batch_size, self.num_workers = clip_frames, batch_size, num_workers
        self.shuffle_buffer, self.resampled, self.seed = shuffle_buffer, resampled, seed
        self._resume_batches = 0

    def train_dataloader(self) -> DataLoader:
        rank, world = (self.trainer.global_rank, self.trainer.world_size) if self.trainer is not None else (None, None)
        stream = ClipStream(self.shard_paths, self.clip_frames, self.raster, self.batch_size, self.seed,
                            self.shuffle_buffer, self.resampled, skip_batches=self._resume_batches,
                            rank=rank, world_size=world, agent_negatives=self.agent_negatives,
                            agent_specks=self.agent_specks)
        if self._resume_batches:
            log.info("resuming data stream: skipping %d batches per rank", self._resume_batches)
        if self.agent_negatives:
            log.info("agent negatives: the data workers paint the agents out of each window (specks: %d)",
                     self.agent_specks)
        world = world or 1
        workers = self.num_workers
        if not self.resampled and 0 < len(self.shard_paths) // world < workers:
            workers = len(self.shard_paths) // world
            log.warning("only %d shard(s) per rank: using %d data worker(s) instead of %d",
                        len(self.shard_paths) // world, workers, self.num_workers)
        return DataLoader(stream, batch_size=self.batch_size, num_workers=workers,
                          persistent_workers=workers > 0, pin_memory=torch.cuda.is_available())

    def on_before_batch_transfer(self, batch, dataloader_idx: int):
        """The erased windows of the windows that had agents, plain then specks, as ``negatives`` (on the host)."""
        return gather_negatives(batch) if "erased" in batch else batch

    def on_after_batch_transfer(self, batch, dataloader_idx: int):
        """uint8 travels to the device (4x less traffic); scale to [-1, 1] there."""
        for key in ("video", "negatives"):
            if key in batch:
                batch[key] = uint8_to_pixels(batch[key])
        return batch

    def state_dict(self) -> dict:
        consumed = self.trainer.global_step if self.trainer is not None else 0
        return {"batches_consumed": int(consumed), "seed": self.seed, "shards": len(self.shard_paths)}

    def load_state_dict(self, state: dict) -> None:
        if state.get("seed") != self.seed or state.get("shards") != len(self.shard_paths):
            log.warning("data seed or shard count changed since the checkpoint: data position not restored")
            return
        self._resume_batches = int(state.get("batches_consumed", 0))
