# demo: the `make demo` run on CPU. A fixed number of iterations, so the same command does the same work
# on any machine (and the same model on the same CPU; another CPU's float rounding gives another run);
# frames at the cpu raster (32x18, conf/raster/cpu.yaml).
# The network is the probe's (conf/train/probe.yaml): the BatchNorm synthesis at width 1/8 with mode
# seeking, chosen with `vgtraj bench capacity` and `vgtraj bench learn` (numbers in docs/learning.md),
# except that R1 gamma stays 1 and the noise periods 8-128 frames here (the probe: 0.1 and 32-256). On
# the demo's SUMO clips, gamma 0.1 drew 0.18x the real agents per frame at 750 iterations, the slower
# noise 0.28x, both 0.94x with the ego in 38 % of frames; these settings drew 0.74x in that run, and
# 0.15-0.49x with other seeds or on another CPU: one run is not a measurement (docs/learning.md).
# On top of that network: D also scores the real batch with its agents painted out as fakes
# (model.agent_negatives 0.5; left alone D barely looks at agents, a third of real windows showing none) and
# G's clips are clipped to the pixel range (generator.output_clamp). Over seeds 0/1/2 at 750 iterations
# that drew 0.93x / 1.30x / 0.44x the real agents per frame against 0.38x / 0.49x / 0.15x without, with
# lane share 0.185 / 0.072 / 0.170 against 0.16 / 0.24 / 0.22 (docs/learning.md). The agents are still
# specks (median 1.4 m^2, real 7.6): eval/structure/agent_area_m2 says so.
# And a coverage pull (model.coverage 100, coverage_match assignment): every fake clip of the batch is
# matched one-to-one to a real clip of least total L1 and pulled towards it, beside the GAN loss, so no
# fake is left to drift into junk: over seeds 0/1/2 at 750 iterations, lanes 0.91x /
# 0.89x / 0.81x of the real share, agents 0.57x / 0.77x / 1.60x, the ego in 1.00 / 1.00 / 0.96 of frames,
# every sample a clean road scene, many with soft agent-coloured blobs ahead of and behind the ego in its
# lane; without it lanes 0.56x / 0.39x / 0.60x and agents 1.11x / 0.76x / 0.20x (docs/learning.md,
# session 22). The weight falls linearly from 100 to 30 over the run (model.coverage_end 30): read as the
# final report reads it (64 clips of 15 s, `vgtraj eval --num 64`), seeds 0/1/2 drew agents 0.66x / 1.21x /
# 1.12x of the real clips' per frame, lanes 0.87x / 0.79x / 0.82x, variation_rank 5.4 / 6.2 / 4.4, mean JSD
# 0.432 / 0.467 / 0.486, against 0.32x / 0.83x / 0.98x, 0.89x / 0.89x / 0.85x, 3.5 / 3.2 / 4.0 and 0.483 /
# 0.471 / 0.473 at a constant 100, with more unknown blobs (0.5-1.3 per frame against 0.3-0.4) and the ego
# in 0.87 of one seed's frames (docs/learning.md, session 23). The blobs are not yet crisp boxes (detected
# agents 1.4 m^2, real 5.8) and change too little from frame to frame (temporal_l1 0.0013, real 0.008),
# and they do not last as cars do: over seeds 0/1/2, 69 / 74 / 78 % of the tracked detections sit in tracks of
# 2 s or more, real 92 %, with 11-15 tracks per clip, real 5.4 (summary.md's tracks table; session 24).
# And local noise (generator.local_noise 4): four slowly varying noise maps (Gaussian over 16 frames) on
# the 8x5 grid of temporal block T4, so a cell can decide for itself whether an agent is there. Over seeds
# 0/1/2 at 750 iterations, read as the final report reads it (session 27, an AVX-512 host), mean JSD
# 0.447 / 0.435 / 0.431 against 0.487 / 0.478 / 0.508 without (the seven non-light features 0.289 /
# 0.274 / 0.269 against 0.340 / 0.329 / 0.368; the sizes feature 0.49-0.55 against 0.63-0.76), agents
# 0.98x / 1.23x / 1.02x (0.86x / 1.27x / 0.74x), lanes 0.79x / 0.84x / 0.81x (0.83x / 0.79x / 0.82x);
# the blobs are still soft, and flicker about as much (2-s share 0.66 / 0.73 / 0.68 against 0.63 / 0.82
# / 0.73). Capacity ratio 0.104 either way (bench capacity --shards, 200 steps); G +3,456 parameters.
# Those runs filtered the maps over all noise frames; filtered only where T4 reads them (74fe80a) the
# float rounding differs: seeds 0/1/2 read mean JSD 0.476 / 0.414 / 0.447, agents 0.96x / 0.84x / 1.02x,
# lanes 0.82x / 0.78x / 0.81x (seed 0: `make demo` from a fresh clone).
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
  generator: {filters_per_channel: 16, w_dim: 128, min_period: [8, 16], max_period: [64, 128],
              frame_channels: [128, 128, 128, 128], rgb_gain: 1.0,
              synthesis: batchnorm, output_clamp: true, local_noise: 4}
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
