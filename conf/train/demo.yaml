# demo: the `make demo` run on CPU: a fixed 750 iterations, so the same command does the same work on any
# machine (and trains the same weights on the same CPU; another CPU's float rounding gives another run),
# on frames at the cpu raster (32x18, conf/raster/cpu.yaml). Each choice was measured on the demo's SUMO
# clips at 750 iterations in several seeds, read as the final report reads it (`vgtraj eval --num 64`);
# docs/learning.md has the runs, sessions 20-29, and what failed on the way:
# - the network is the probe's (conf/train/probe.yaml: the BatchNorm synthesis at width 1/8 with mode
#   seeking), chosen with `vgtraj bench capacity` and `vgtraj bench learn`; here R1 gamma 1 and noise
#   periods of 8-128 frames;
# - model.agent_negatives 0.5: D also scores the real windows with their agents painted out as fakes
#   (left alone, D barely looks at agents: a third of real windows show none);
# - generator.output_clamp: G's clips clipped to the pixel range, gradients passed straight through;
# - model.coverage 100 falling to coverage_end 30, coverage_match assignment: every fake of the batch is
#   matched one-to-one to a real clip and pulled towards it by L1, so no sample drifts into junk;
# - generator.local_noise 4: slowly varying noise maps on the 8x5 grid of block T4, so a cell can decide
#   for itself whether an agent is there;
# - generator.head layered with model.category_pull 10 (sessions 29-30): G paints each pixel from the
#   palette's ground colours, one flat colour of the agent band or a signal colour, and a cross-entropy
#   pull on those categories keeps a pixel from sticking in a wrong layer (without it one seed in three
#   lost the ego);
# - generator.head_decode argmax (session 30): every sample (generation, previews, scene evaluation)
#   paints each pixel in its most likely layer, as the renderer does, while training stays soft. Over
#   seeds 0/1/2: agents 0.79x / 0.74x / 0.65x the real count per frame as boxes of 3.6 / 4.3 / 5.0 m^2
#   (real 5.76; drawn soft 2.5-3.2), lanes 0.98x, the ego in every frame, 0.00-0.01 unknown blobs per
#   frame (soft 0.18-0.27), mean JSD 0.332 / 0.344 / 0.352 (soft 0.406 / 0.404 / 0.400). With the pull
#   at 3 the decoded seed 0 kept only 0.43x the real agents.
# Watch runs/demo/train/samples/iter-*.gif (real clips on top, G_ema below) and runs/demo/train/report.html
# (learning curves of the structural read and the nine JSDs, redrawn at every scene evaluation).
#   vgtraj train --config demo --data.shards runs/demo/shards
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  max_steps: 750
  log_every_n_steps: 25
  default_root_dir: runs/demo/train
model:
  width_mult: 0.125
  beta1: 0.5
  gen_frames: 16
  lr_g: 0.0002
  lr_d: 0.002
  mode_seeking: 0.02
  r1_gamma: 1.0
  r1_interval: 16
  ema_half_life_kimg: 0.5
  ema_rampup_kimg: 0.05
  agent_negatives: 0.5
  coverage: 100
  coverage_match: assignment
  coverage_end: 30
  category_pull: 10
  generator: {filters_per_channel: 16, w_dim: 128, min_period: [8, 16], max_period: [64, 128],
              frame_channels: [128, 128, 128, 128], rgb_gain: 1.0,
              synthesis: batchnorm, output_clamp: true, local_noise: 4, head: layered,
              head_decode: argmax}
  discriminator: {rgb_channels: 128, square: false, mbstd_group: 4, epilogue_channels: 512, dense_channels: 512,
                  epilogue_layers: 2}
  augment: {color: false, translation: 0.0, cutout: 0.0, time_stretch: false}
data:
  shards: runs/demo/shards
  clip_frames: 16
  batch_size: 16
  num_workers: 1
  shuffle_buffer: 256
run:
  checkpoint_every: 250
samples:
  every: 250
scene_eval:
  every: 250
  num_clips: 16
  seconds: 3.2
