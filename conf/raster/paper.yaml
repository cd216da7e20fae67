# The paper's BEV occupancy videos: 96x54 portrait, ego black at the centre facing up, ~5 px/m
# (window 19.2 m along the ego heading x 10.8 m across), 10 fps, 15-s clips, 40% turning clips.
height: 96
width: 54
ppm: 5.0
fps: 10
clip_seconds: 15
stride_seconds: 5
min_seconds: 0
lane_width_m: 1.5
light_diameter_m: 2.0
turn_threshold_deg: 30
turn_fraction: 0.4
# reach it by repeating turning windows (shifted starts, else marked duplicates); every window is kept
turn_balance: oversample
palette:
  background: [255, 255, 255]
  lane: [200, 200, 200]
  ego: [0, 0, 0]
  red: [255, 0, 0]
  yellow: [255, 210, 0]
  green: [0, 200, 0]
# static map canvas at 2x the output resolution: lane edges exact to 1/4 px (4 -> 1/8 px, ~10% slower)
map_supersample: 2
map_tile_m: 64
