# demo: CPU, stops after 10 minutes of training (trainer.max_time) whatever the machine's speed; a
# narrow network on 16-frame windows. Watch runs/.../samples/iter-*.gif (real clips on top, G_ema
# below): the white background, grey lanes and the black ego box come first, moving boxes later.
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
  lr_g: 0.003
  lr_d: 0.002
  r1_gamma: 1.0
  r1_interval: 16
  ema_half_life_kimg: 0.02
  ema_rampup_kimg: 0.05
  generator: {filters_per_channel: 16, w_dim: 64, min_period: [8, 16], max_period: [64, 128]}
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
