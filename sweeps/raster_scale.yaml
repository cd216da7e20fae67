# Sweep over the rasterization scale (pixels per metre; the metric window stays 19.2 m x 10.8 m, so the
# frame size follows: 3 px/m -> 58x32 ... 8 px/m -> 154x86). Each trial rasterizes the same scenes at one
# scale, trains the `demo` preset, generates `num` clips and evaluates them against that scale's real clips.
#   with a W&B server:  wandb sweep sweeps/raster_scale.yaml && wandb agent ENTITY/vgtraj/SWEEP_ID
#   offline:            vgtraj sweep sweeps/raster_scale.yaml [--max-trials N] [--dry-run]
# Build the scenes first (e.g. `make demo` leaves SUMO scenes in runs/demo/scenes), or point `scenes`
# at ScenarioNet/WOMD files. train_args is passed to `vgtraj train` as extra overrides.
name: raster_scale
project: vgtraj
program: vgtraj
command:
  - ${env}
  - vgtraj
  - sweep-trial
  - ${args}
method: grid
metric:
  name: eval/mean_jsd
  goal: minimize
parameters:
  raster_config:
    values:
      - conf/raster/scale_3.yaml
      - conf/raster/scale_4.yaml
      - conf/raster/scale_5.yaml
      - conf/raster/scale_6.yaml
      - conf/raster/scale_8.yaml
  scenes:
    value: runs/demo/scenes
  train_config:
    value: conf/train/demo.yaml
  train_args:
    value: ""
  num:
    value: 16
  seconds:
    value: 15
  out:
    value: runs/sweeps/raster_scale
