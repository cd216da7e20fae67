# Heavy traffic: departures faster than the networks drain (queues grow over the run), egos with
# more neighbours. Below a period of ~0.2 s the networks gridlock and SUMO teleports vehicles.
demand:
  period: [0.4, 0.6]
min_neighbors: 8
