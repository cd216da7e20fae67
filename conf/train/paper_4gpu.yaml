# paper_4gpu: the seed paper's run: 4 GPUs, DDP, bf16-mixed, total batch 8 (2 per GPU), 100k iterations.
#   vgtraj train --config conf/train/paper_4gpu.yaml --data.shards /data/womd_shards
# Shards must number >= 4 GPUs x data.num_workers (ideally a multiple) for exact, disjoint splits;
# otherwise set --data.resampled true. DDP wraps G and D in one module, so unused parameters are
# expected in each phase (ddp_find_unused_parameters_true).
seed_everything: 0
trainer:
  accelerator: gpu
  devices: 4
  strategy: ddp_find_unused_parameters_true
  precision: bf16-mixed
  max_steps: 100000
  log_every_n_steps: 50
  default_root_dir: runs/paper_4gpu
model:
  width_mult: 1.0
  gen_frames: 160
  r1_gamma: 1.0
  r1_interval: 16
  ema_half_life_kimg: 37.0
  ema_rampup_kimg: 200.0
data:
  clip_frames: 128
  batch_size: 2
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
