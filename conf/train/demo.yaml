# demo: CPU, stops after 10 minutes of training (trainer.max_time) whatever the machine's speed.
# Watch runs/demo/train/samples/iter-*.gif (real clips on top, G_ema below); losses in metrics.csv.
# What 10 minutes buys here (2 vCPUs, 790-920 iterations measured): white background, a sharp dark ego box at
# the centre, faint vertical lane smears; lanes and other agents' boxes need longer runs (see README,
# "How far the demo gets"), e.g. --trainer.max_time 00:00:35:00 --ckpt_path .../last.ckpt continues.
#   vgtraj train --config conf/train/demo.yaml --data.shards runs/demo/shards
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  max_steps: -1  # no step limit: max_time ends the run
  max_time: "00:00:10:00"
  log_every_n_steps: 5
  default_root_dir: runs/demo/train
model:
  # 1/16 of the paper's widths, but the full-resolution layers wider than that (a 2-channel first
  # layer cannot tell the palette's colours apart and G drifts in tint): G's per-frame blocks 16 and 8
  # channels, D's first layer 8.
  width_mult: 0.0625
  gen_frames: 16
  lr_g: 0.004
  lr_d: 0.003
  r1_gamma: 1.0
  r1_interval: 16
  ema_half_life_kimg: 0.02
  ema_rampup_kimg: 0.05
  # D-input blur fading over the first 2k clips: D compares layouts before exact colours and edges
  blur_sigma: 4.0
  blur_fade_kimg: 2.0
  generator: {filters_per_channel: 16, w_dim: 64, min_period: [8, 16], max_period: [64, 128],
              frame_channels: [256, 256, 128, 128]}
  # no square padding: D sees the 96x54 frame only (44 % less D compute than the 96x96 square)
  discriminator: {rgb_channels: 128, square: false}
  # colour jitter, translation and cut-out off: they guard D against overfitting in long runs, but in
  # ~1000 iterations they only hide where D should find the centred ego box and the lanes
  augment: {color: false, translation: 0.0, cutout: 0.0}
data:
  shards: runs/demo/shards
  clip_frames: 16
  batch_size: 2
  num_workers: 1
  shuffle_buffer: 32
run:
  checkpoint_every: 200
samples:
  every: 100
