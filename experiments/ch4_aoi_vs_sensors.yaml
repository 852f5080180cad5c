# Thesis ch. 4, Fig. "ground sensorsn": mean AoI against J = 100..400 at I=20. Claims: the AoI
# grows with J; at J=400 MF-HPPO is below RSTD by 38 % and below MADQN by 17 %.
name: ch4_aoi_vs_sensors
thesis: "ch. 4, Fig. ground sensorsn (AoI vs J, I=20)"
claim: >-
  The average AoI increases uniformly with the number of sensors; at J=400 MF-HPPO
  outperforms RSTD by 38 % and MADQN by 17 %.
scenario: mfhppo_paper
sweep:
  sensors.count: [100, 200, 300, 400]
policies:
  - {name: mf_hppo, algo: mf_hppo, episodes: 3000}
  - {name: madqn, algo: madqn, episodes: 3000}
  - {name: rstd, heuristic: rstd}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: line, x: sensors.count, y: aoi_mean_s, title: "ch. 4: mean AoI vs J (I=20)"}
checks:
  - text: "J=400: MF-HPPO vs RSTD"
    metric: aoi_mean_s
    of: {policy: mf_hppo, sensors.count: 400}
    against: {policy: rstd, sensors.count: 400}
    thesis_change_pct: -38
  - text: "J=400: MF-HPPO vs MADQN"
    metric: aoi_mean_s
    of: {policy: mf_hppo, sensors.count: 400}
    against: {policy: madqn, sensors.count: 400}
    thesis_change_pct: -17
  - text: "MF-HPPO: J 100 -> 400"
    metric: aoi_mean_s
    of: {policy: mf_hppo, sensors.count: 400}
    against: {policy: mf_hppo, sensors.count: 100}
    expect: higher
