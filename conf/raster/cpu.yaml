# cpu: the frame of the CPU presets (`make demo`, `vgtraj bench learn`): the paper's metric window
# (19.2 m x 10.8 m) at 5/3 px/m -> 32x18, a point on the paper's raster-scale axis small enough for a
# GAN to learn in minutes on two vCPUs. Everything else as in paper.yaml; GPUs train `paper` (96x54).
ppm: 1.6667
window_along_m: 19.2
window_across_m: 10.8
fps: 10
clip_seconds: 15
stride_seconds: 5
lane_width_m: 1.5
light_diameter_m: 2.0
turn_threshold_deg: 30
turn_fraction: 0.4
