# Fixed evaluation settings: the same bins for every run, so divergences are comparable across runs.
# Values outside [lo, hi] are counted in the first/last bin (no mass is dropped).
# JSD is computed with log base 2 (bounded in [0, 1]); W1 on the raw samples in the feature's unit.
jsd_base: 2
bootstrap: 200          # bootstrap resamples (clips with replacement) for the generated-vs-real JSD interval
floor_splits: 200       # real-vs-real splits at the generated sample size for the floor and its interval
interval: [0.05, 0.95]  # quantiles reported as the interval
seed: 0
stats:
  near_light_m: 10.0       # a light is "near" within this distance of the ego centre
  lane_half_width_m: 2.0   # lateral gate for red-light violations
  split_gate_m: 2.0        # a birth/death this close to another object counts as split/merge
features:
  sizes:               {lo: 0.0,  hi: 30.0, bins: 60, unit: "m²",     label: "object size"}
  min_center_distance: {lo: 0.0,  hi: 25.0, bins: 50, unit: "m",      label: "min centre-to-centre distance"}
  density:             {lo: -0.5, hi: 10.5, bins: 11, unit: "objects", label: "identified objects per frame"}
  unknown_per_frame:   {lo: -0.5, hi: 10.5, bins: 11, unit: "objects", label: "unknown objects per frame"}
  rel_speed:           {lo: -25.0, hi: 25.0, bins: 100, unit: "m/s",  label: "relative speed along the ego heading"}
  rel_accel:           {lo: -12.0, hi: 12.0, bins: 48, unit: "m/s²",  label: "relative acceleration along the ego heading"}
  min_edge_distance:   {lo: 0.0,  hi: 20.0, bins: 40, unit: "m",      label: "min edge-to-edge distance"}
  ego_speed_green:     {lo: 0.0,  hi: 20.0, bins: 40, unit: "m/s",    label: "ego speed near green light"}
  ego_speed_red:       {lo: 0.0,  hi: 20.0, bins: 40, unit: "m/s",    label: "ego speed near red light"}
  # extra features (reported, not in the mean over the nine)
  rel_speed_magnitude: {lo: 0.0,  hi: 25.0, bins: 50, unit: "m/s",    label: "relative speed (magnitude)"}
  rel_accel_magnitude: {lo: -12.0, hi: 12.0, bins: 48, unit: "m/s²",  label: "d|relative velocity|/dt"}
