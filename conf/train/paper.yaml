# paper: the seed paper's setup on one GPU: full-width low-resolution LongVideoGAN (~83M G, ~46M D
# parameters at width_mult 1), 96x54 frames (from the shards' meta), 128-frame windows cropped from 160
# generated frames, batch 8, 100k iterations, FP32 like the original. See paper_4gpu.yaml for 4 GPUs.
#   vgtraj train --config conf/train/paper.yaml --data.shards /data/womd_shards
# FVD: pass --fvd.i3d_path /path/to/i3d_torchscript.pt (without it: one warning, no FVD).
seed_everything: 0
trainer:
  accelerator: gpu
  devices: 1
  precision: 32-true
  max_steps: 100000
  log_every_n_steps: 50
  default_root_dir: runs/paper
model:
  width_mult: 1.0
  gen_frames: 160
  lr_g: 0.003
  lr_d: 0.002
  beta1: 0.0
  beta2: 0.99
  r1_gamma: 1.0
  r1_interval: 16
  ema_half_life_kimg: 37.0   # ~4,600 iterations at batch 8
  ema_rampup_kimg: 200.0     # ramped over the first 25k iterations at batch 8
data:
  clip_frames: 128
  batch_size: 8
  num_workers: 4
  shuffle_buffer: 256
run:
  checkpoint_every: 5000
samples:
  every: 1000
fvd:
  every: 5000
  num_clips: 256
# learning curves without I3D weights: tracks from 80 G_ema clips of 15 s vs the real ones (the paper's
# 80-vs-120 protocol), the nine JSDs and the structural read to W&B and metrics.csv, report.html redrawn
scene_eval:
  every: 5000
  num_clips: 80
  seconds: 15.0
