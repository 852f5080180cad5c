# Thesis ch. 4, Fig. "conv": convergence of MF-HPPO with and without the LSTM layer at I=20
# and I=30 (J=100). Claims: MF-HPPO (I=30) reaches the lowest AoI, 33 % and 66 % below
# MF-HPPO without LSTM at I=20 and I=30.
name: ch4_convergence
thesis: "ch. 4, Fig. conv (convergence with and without LSTM, I=20 and 30)"
claim: >-
  MF-HPPO (I=30) achieves the lowest AoI compared to MF-HPPO without the LSTM layer (I=20
  and 30), with a gain of 33 % and 66 %.
scenario: mfhppo_paper
sweep:
  fleet.count: [20, 30]
policies:
  - {name: mf_hppo, algo: mf_hppo, episodes: 3000}
  - {name: mf_hppo_no_lstm, algo: mf_hppo_no_lstm, episodes: 3000}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: curve, y: cost, series: [policy, fleet.count], title: "ch. 4: convergence"}
checks:
  - text: "MF-HPPO I=30 vs no LSTM I=20"
    metric: aoi_mean_s
    of: {policy: mf_hppo, fleet.count: 30}
    against: {policy: mf_hppo_no_lstm, fleet.count: 20}
    thesis_change_pct: -33
  - text: "MF-HPPO I=30 vs no LSTM I=30"
    metric: aoi_mean_s
    of: {policy: mf_hppo, fleet.count: 30}
    against: {policy: mf_hppo_no_lstm, fleet.count: 30}
    thesis_change_pct: -66
