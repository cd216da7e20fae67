"""Tiny synthetic shards for the training tests (moving boxes on a lane), so they need no rasterizer."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vgtraj.shards import Clip, iter_clips, write_shard

PALETTE = {"background": [255, 255, 255], "lane": [200, 200, 200], "ego": [0, 0, 0],
           "red": [230, 30, 30], "yellow": [240, 200, 0], "green": [30, 180, 60]}


def box_clip(key: str, num_frames: int, height: int, width: int, seed: int) -> Clip:
    """White frame, grey lane, black ego at the centre, one coloured box sliding down at its own speed."""
    rng = np.random.default_rng(seed)
    frames = np.full((num_frames, height, width, 3), 255, np.uint8)
    lane = width // 2
    frames[:, :, lane - 1:lane + 1] = PALETTE["lane"]
    bh, bw = max(2, height // 8), max(2, width // 5)
    cy, cx = height // 2, width // 2
    frames[:, cy - bh // 2:cy + bh // 2, cx - bw // 2:cx + bw // 2] = PALETTE["ego"]
    color = rng.integers(40, 220, 3).astype(np.uint8)
    col = int(rng.integers(0, width - bw))
    row, speed = float(rng.uniform(0, height)), float(rng.uniform(0.5, 2.0))
    for t in range(num_frames):
        r = int(row + speed * t) % height
        frames[t, r:r + bh, col:col + bw] = color
    meta = {"clip_id": key, "source": "synthetic", "scenario_id": key, "height": height, "width": width,
            "ppm_along": 5.0, "ppm_across": 5.0, "fps": 10.0, "num_frames": num_frames, "window_start": 0,
            "whole_scene": False, "turning": False, "seed": seed, "agent_colors": {"a": color.tolist()},
            "palette": PALETTE}
    return Clip(key=key, frames=frames, meta=meta)


def make_box_shards(folder: Path, shards: int = 2, per_shard: int = 4, num_frames: int = 12, height: int = 24,
                    width: int = 16, short_every: int = 0) -> Path:
    """``shards`` shard files of ``per_shard`` clips; every ``short_every``-th clip is too short to train on."""
    folder.mkdir(parents=True, exist_ok=True)
    for s in range(shards):
        clips = []
        for i in range(per_shard):
            n = s * per_shard + i
            frames = 2 if short_every and n % short_every == short_every - 1 else num_frames
            clips.append(box_clip(f"s{s:02d}_c{i:03d}", frames, height, width, seed=n))
        write_shard(folder / f"train-{s:04d}.tar", clips)
    return folder


def test_box_shards_round_trip(tmp_path):
    folder = make_box_shards(tmp_path, shards=1, per_shard=3, short_every=3)
    clips = list(iter_clips(folder))
    assert [c.num_frames for c in clips] == [12, 12, 2]
    assert clips[0].frames.shape == (12, 24, 16, 3) and clips[0].meta["fps"] == 10.0
    # the box moves: consecutive frames differ, the ego pixel stays black
    assert (clips[0].frames[0] != clips[0].frames[5]).any()
    assert (clips[0].frames[:, 12, 8] == 0).all()


# A tiny VideoGAN (24x16 frames, 8-frame windows) that trains a few iterations in seconds on CPU.
TINY_GENERATOR = '{"filters_per_channel": 8, "w_dim": 32, "min_period": [4, 6], "max_period": [12, 16]}'
# at 1/32 width the reference's first D layer would have one channel, too few to see colours
TINY_DISCRIMINATOR = '{"rgb_channels": 256, "channels": [128, 128, 256, 256], "epilogue_channels": 512, "dense_channels": 512}'


def tiny_train_args(shards: Path, root: Path, max_steps: int, every: int = 2, extra: list[str] = ()) -> list[str]:
    return ["--data.shards", str(shards), "--data.clip_frames", "8", "--data.batch_size", "2",
            "--data.num_workers", "0", "--data.shuffle_buffer", "4", "--model.gen_frames", "10",
            "--model.width_mult", "0.03125", "--model.generator", TINY_GENERATOR,
            "--model.discriminator", TINY_DISCRIMINATOR, "--model.r1_interval", "2",
            "--model.ema_half_life_kimg", "0.01", "--model.ema_rampup_kimg", "0.005",
            "--model.blur_sigma", "1.0", "--model.blur_fade_kimg", "0.012",  # fades over 6 iterations
            "--trainer.max_steps", str(max_steps), "--trainer.default_root_dir", str(root),
            "--trainer.accelerator", "cpu", "--trainer.devices", "1", "--trainer.enable_progress_bar", "false",
            "--trainer.enable_model_summary", "false", "--trainer.log_every_n_steps", "1",
            "--run.checkpoint_every", str(every), "--run.wandb", "false", "--samples.every", str(every), *extra]


_RUNS: dict[str, Path] = {}


def trained_run(tmp_root: Path) -> Path:
    """Train the tiny model for 4 iterations once per test session (checkpoints at 2 and 4)."""
    if "run" not in _RUNS:
        from vgtraj.training.cli import run_train

        shards = make_box_shards(tmp_root / "shards", shards=2, per_shard=4, short_every=4)
        root = tmp_root / "run"
        run_train(tiny_train_args(shards, root, max_steps=4))
        _RUNS["run"] = root
    return _RUNS["run"]
