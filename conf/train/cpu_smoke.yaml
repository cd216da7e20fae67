# cpu_smoke: a tiny network for a handful of iterations on CPU (well under a minute here); it proves
# the whole training path and writes checkpoints/last.ckpt. Any raster size: H x W and fps come from
# the shards' meta.
#   vgtraj train --config conf/train/cpu_smoke.yaml --data.shards DIR [--trainer.default_root_dir D]
# trainer.max_steps counts iterations (one G step + one D step [+ lazy R1] each).
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  max_steps: 4
  log_every_n_steps: 1
  enable_model_summary: false
  default_root_dir: runs/cpu_smoke
model:
  width_mult: 0.03125
  gen_frames: 20
  r1_interval: 2
  ema_half_life_kimg: 0.01
  ema_rampup_kimg: 0.005
  generator: {filters_per_channel: 8, w_dim: 32, min_period: [4, 6], max_period: [12, 16]}
data:
  shards: runs/demo/shards
  clip_frames: 16
  batch_size: 2
  num_workers: 0
run:
  checkpoint_every: 2
samples:
  every: 2
scene_eval:  # once, at the end: proves the learning-curve path (tracks from G_ema samples, report.html)
  every: 4
  num_clips: 2
  seconds: 2.0
