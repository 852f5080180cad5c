# Thesis ch. 4, Fig. "multiuavn": mean AoI against the number of UAVs I = 1..30 (J=100,
# uniform layout). Claims: I 1 -> 30 lowers the mean AoI by 61 % for MF-HPPO and by 37 % for
# MADQN.
name: ch4_aoi_vs_uavs
thesis: "ch. 4, Fig. multiuavn (AoI vs I)"
claim: >-
  Increasing the number of UAVs from 1 to 30 decreases the average AoI by 61 % for MF-HPPO
  and by 37 % for MADQN.
scenario: mfhppo_paper
sweep:
  fleet.count: [1, 5, 10, 20, 30]
policies:
  - {name: mf_hppo, algo: mf_hppo, episodes: 3000}
  - {name: mf_hppo_no_lstm, algo: mf_hppo_no_lstm, episodes: 3000}
  - {name: madqn, algo: madqn, episodes: 3000}
  - {name: rstd, heuristic: rstd}
  - {name: max_aoi, heuristic: max_aoi}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: line, x: fleet.count, y: aoi_mean_s, title: "ch. 4: mean AoI vs I (J=100)"}
checks:
  - text: "MF-HPPO: I 1 -> 30"
    metric: aoi_mean_s
    of: {policy: mf_hppo, fleet.count: 30}
    against: {policy: mf_hppo, fleet.count: 1}
    thesis_change_pct: -61
  - text: "MADQN: I 1 -> 30"
    metric: aoi_mean_s
    of: {policy: madqn, fleet.count: 30}
    against: {policy: madqn, fleet.count: 1}
    thesis_change_pct: -37
