# Small and fast: a few short scenes for smoke tests and `bench raster`. Unset knobs keep the defaults.
networks: 1
scenes_per_network: 2
seconds: 10.0
warmup: 60.0
net:
  grid_number: [3, 4]
  spider_circles: [2, 3]
  rand_iterations: [20, 30]
demand:
  period: [0.35, 0.5]       # denser, so a short warm-up already fills the network
egos_per_window: 3
