# Scale sweep: the paper's metric window (19.2 m x 10.8 m) at 4 px/m; height/width follow,
# rounded to even pixel counts. Everything else as in paper.yaml.
ppm: 4
window_along_m: 19.2
window_across_m: 10.8
fps: 10
clip_seconds: 15
stride_seconds: 5
lane_width_m: 1.5
light_diameter_m: 2.0
turn_threshold_deg: 30
turn_fraction: 0.4
# reach it by repeating turning windows (shifted starts, else marked duplicates); every window is kept
turn_balance: oversample
