# Thesis ch. 4 (MF-HPPO) setting: I = 20 UAVs at 120 m over J = 100 sensors
# (square layout), 40-frame episodes, AoI problem; the radio has no coverage
# limit (the link budget at modulation 5 limits it to about 300 m).
name: mfhppo_square
description: Thesis ch. 4 AoI setting (I=20, J=100, square layout, 40-frame episodes)
problem: aoi
aoi_modulation: 5
time:
  duration_s: 40
sensors:
  count: 100
  layout: square
  seed: 11
channel:
  coverage_radius_m: null
fleet:
  count: 20
  altitude_m: 120
  start: random
policy:
  default: max_aoi
run:
  seed: 1
  output_dir: results/mfhppo_square
