# probe: the learnability probe's network (`vgtraj bench learn`): toy traffic at 32x18, 16 frames, CPU.
# The BatchNorm synthesis at width 1/8, batch 16, Adam beta1 0.5, lr 0.0002 / 0.002, mode seeking 0.02,
# R1 gamma 0.1, noise periods of 32-256 frames: the best of the runs in docs/learning.md (all 6 checks at
# 1,150 iterations, 19 min).
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  max_steps: 1150
  log_every_n_steps: 25
  enable_model_summary: false
  default_root_dir: runs/probe/train
model:
  width_mult: 0.125
  beta1: 0.5
  gen_frames: 16
  lr_g: 0.0002
  lr_d: 0.002
  mode_seeking: 0.02
  r1_gamma: 0.1
  r1_interval: 16
  ema_half_life_kimg: 0.5
  ema_rampup_kimg: 0.05
  generator: {filters_per_channel: 16, w_dim: 128, min_period: [32, 64], max_period: [128, 256],
              frame_channels: [128, 128, 128, 128], rgb_gain: 1.0,
              synthesis: batchnorm}
  discriminator: {rgb_channels: 128, square: false, mbstd_group: 4, epilogue_channels: 512, dense_channels: 512,
                  epilogue_layers: 2}
  augment: {color: false, translation: 0.0, cutout: 0.0, time_stretch: false}
data:
  shards: runs/probe/real
  clip_frames: 16
  batch_size: 16
  num_workers: 1
  shuffle_buffer: 256
run:
  checkpoint_every: 500
samples:
  every: 250
scene_eval:
  every: 500
  num_clips: 8
  seconds: 1.6
