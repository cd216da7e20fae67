# SUMO scene generation: every knob, with the built-in defaults (vgtraj.sources.sumo.SumoConfig).
# Use:  vgtraj sumo --out DIR --config conf/sumo/default.yaml   (CLI flags override these values)
networks: 2                 # networks simulated, one process each
scenes_per_network: 5       # scenes cut from each network
seconds: 15.0               # length of one scene (s)
seed: 0                     # master seed: same seed -> byte-identical scenes
step_length: 0.1            # SUMO step (s) = the scene's dt
warmup: 200.0               # simulated before the first scene so the network is full (s)
warmup_step: 1.0            # the warm-up runs at this coarse step, 10x cheaper (set 0.1 to disable)
settle: 5.0                 # s at step_length after the warm-up, before the first window
net_kinds: [grid, spider, random, perturbed_grid]   # one is drawn per network from the seed
net:                        # netgenerate; [lo, hi] ranges are drawn uniformly per network
  grid_number: [3, 5]       # junctions per side
  grid_length: [100.0, 200.0]
  spider_arms: [3, 6]
  spider_circles: [2, 4]
  spider_radius: [80.0, 150.0]
  rand_iterations: [25, 50]
  rand_min_distance: [80.0, 120.0]   # also the perturbed grid's spacing
  rand_max_distance: [150.0, 250.0]
  perturb: [8.0, 20.0]      # sd (m) of node offsets of the perturbed grid
  max_lanes: 3              # lanes per edge drawn from 1..max_lanes (--random-lanenumber)
  speed: 13.89              # speed limit (m/s)
  tls_threshold: 40         # --tls.guess.threshold: signals at junctions with >= 3 incoming roads
  tls_type: actuated        # actuated | static | delay_based (actuated changes far more often)
demand:                     # randomTrips.py
  period: [0.7, 1.2]        # s between departures, drawn per network (< 0.5 saturates: queues grow)
  fringe_factor: 5
  min_trip_distance: 100.0  # m
  num_vtypes: 40            # vTypes sampled from the mix below: varied box sizes
  mix:                      # share, and [mean, sd, min, max] in metres per class
    passenger: {share: 0.62, length: [4.5, 0.35, 3.6, 5.3], width: [1.8, 0.08, 1.6, 2.0], height: [1.5, 0.1, 1.3, 1.8]}
    van: {share: 0.12, vclass: delivery, length: [5.6, 0.5, 4.8, 6.9], width: [2.0, 0.07, 1.85, 2.2], height: [2.3, 0.2, 1.9, 2.8]}
    truck: {share: 0.09, length: [9.0, 2.5, 6.0, 16.5], width: [2.45, 0.05, 2.3, 2.55], height: [3.4, 0.3, 2.8, 4.0]}
    bus: {share: 0.06, length: [12.0, 0.8, 10.5, 13.5], width: [2.55, 0.03, 2.5, 2.6], height: [3.1, 0.1, 2.9, 3.3]}
    motorcycle: {share: 0.06, length: [2.1, 0.15, 1.8, 2.5], width: [0.8, 0.06, 0.7, 0.95], height: [1.4, 0.1, 1.2, 1.6]}
    bicycle: {share: 0.05, length: [1.7, 0.1, 1.5, 1.9], width: [0.6, 0.05, 0.5, 0.7], height: [1.7, 0.1, 1.5, 1.9]}
ego_classes: [passenger, delivery]   # SUMO vClasses an ego may have
ego_radius: 50.0            # m; neighbours counted within this radius (middle frame)
min_neighbors: 4            # other agents an ego needs within ego_radius
ego_min_travel: 5.0         # m the ego must move during its scene
egos_per_window: 2          # scenes around different egos per recorded window
max_record_factor: 3.0      # stop a network after recording factor * scenes * seconds
agent_radius: 100.0         # m; agents that come this close to the ego are kept
map_radius: 150.0           # m; lanes and signals this close to the ego's path are kept
lane_spacing: 1.0           # m between resampled lane centre-line points
time_to_teleport: 120.0     # s a jammed vehicle waits before SUMO teleports it (then marked invalid)
lanechange_duration: 2.0    # s a lane change takes (SUMO's default 0 jumps a whole lane in one step)
max_yaw_rate: 120.0         # deg/s; a faster heading swing (SUMO artefact on sharp junction lanes) ends the track
