# Thesis ch. 3 (MADRL-SA) setting: J = 100 sensors, I = 10 UAVs, queues D = 40,
# 50 battery levels, lambda = 0.3, coverage 250 m, lawnmower strips at 100 m
# ("low altitude"; the chapter gives no number).
name: madrl_sa_paper
description: Thesis ch. 3 packet-loss setting (J=100, I=10, D=40, lawnmower)
problem: packet_loss
time:
  duration_s: 300
sensors:
  count: 100
  layout: uniform
  seed: 3
  queue_len: 40
  battery_levels: 50
  lambda_pkt: 0.3
fleet:
  count: 10
  altitude_m: 100
  trajectory:
    kind: lawnmower
    waypoints: 20
  start: trajectory
policy:
  default: chsa
run:
  seed: 1
  output_dir: results/madrl_sa_paper
