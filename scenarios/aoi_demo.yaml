# Quick AoI demo (thesis ch. 4 problem, small): 3 UAVs fly where their policy sends them
# over 20 sensors for 40-frame episodes; the radio's reach at modulation 5 (about 300 m)
# makes the trajectory matter. The shipped MF-HPPO policy was trained on it.
name: aoi_demo
description: 3 UAVs, 20 sensors, free flight, AoI problem (quick)
problem: aoi
aoi_modulation: 5
area:
  size_m: [800, 800]
time:
  duration_s: 40
sensors:
  count: 20
  layout: uniform
  seed: 5
channel:
  coverage_radius_m: null
fleet:
  count: 3
  altitude_m: 120
  start: random
policy:
  default: max_aoi
run:
  seed: 1
  output_dir: results/aoi_demo
  episodes: 8
