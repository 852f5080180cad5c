# Quick demo: 3 UAVs sweep a 30-sensor field on lawnmower strips and collect
# data under the packet-loss problem (thesis ch. 3). Runs in seconds.
name: demo
description: 3 UAVs, 30 sensors, lawnmower strips, packet-loss problem (quick)
problem: packet_loss
area:
  size_m: [600, 600]
time:
  duration_s: 120
sensors:
  count: 30
  layout: uniform
  seed: 7
fleet:
  count: 3
  altitude_m: 100
  trajectory:
    kind: lawnmower
    waypoints: 20
  start: trajectory
policy:
  default: lqca
run:
  seed: 1
  output_dir: results/demo
  episodes: 8
