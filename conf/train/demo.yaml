# demo: CPU, stops after 10 minutes of training (trainer.max_time) whatever the machine's speed; a
# narrow network on 16-frame windows (8-frame windows are slower on CPU: oneDNN takes a slow 3-D conv
# path). Watch runs/demo/train/samples/iter-*.gif (real clips on top, G_ema below). Measured here: after
# ~500 iterations (10 min, 2 idle vCPUs) G_ema draws a white background and a dark ego box at the centre;
# lanes and other agents' boxes need longer (raise trainer.max_time, e.g. "00:01:00:00").
#   vgtraj train --config conf/train/demo.yaml --data.shards runs/demo/shards
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  max_steps: 100000
  max_time: "00:00:10:00"
  log_every_n_steps: 5
  default_root_dir: runs/demo/train
model:
  width_mult: 0.03125
  gen_frames: 24
  lr_g: 0.004
  lr_d: 0.003
  r1_gamma: 1.0
  r1_interval: 16
  ema_half_life_kimg: 0.02
  ema_rampup_kimg: 0.05
  generator: {filters_per_channel: 16, w_dim: 64, min_period: [8, 16], max_period: [64, 128]}
  # colour jitter off: the palette is exact, and with few iterations a jittered D lets G drift in tint
  # translation and cut-out off too: they guard D against overfitting in long runs, but in ~500
  # iterations they only blur where D expects the centred ego box and the lanes
  augment: {color: false, translation: 0.0, cutout: 0.0}
data:
  shards: runs/demo/shards
  clip_frames: 16
  batch_size: 2
  num_workers: 1
  shuffle_buffer: 32
run:
  checkpoint_every: 50
samples:
  every: 25
