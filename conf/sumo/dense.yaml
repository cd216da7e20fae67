# Heavy traffic: more departures and egos with more neighbours (queues, more interactions).
demand:
  period: [0.25, 0.4]       # below ~0.2 the networks gridlock and SUMO teleports vehicles
min_neighbors: 8
warmup: 300.0
