# Thesis ch. 4, Fig. "clip": MF-HPPO's convergence with clip thresholds 0.2 and 0.3, and
# without the LSTM layer at 0.3. Claim (no numbers): with the LSTM, clip 0.3 trains stably
# and beats the LSTM-less variant at 0.3, which deviates.
name: ch4_clip
thesis: "ch. 4, Fig. clip (clip threshold 0.2 vs 0.3)"
claim: >-
  MF-HPPO with the LSTM layer and clip threshold 0.3 outperforms MF-HPPO without the LSTM
  layer at clip 0.3, which deviates; the LSTM stabilises training.
scenario: mfhppo_paper
policies:
  - {name: mf_hppo_clip02, algo: mf_hppo, episodes: 3000, config: {clip: 0.2}}
  - {name: mf_hppo_clip03, algo: mf_hppo, episodes: 3000, config: {clip: 0.3}}
  - {name: no_lstm_clip03, algo: mf_hppo_no_lstm, episodes: 3000, config: {clip: 0.3}}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: curve, y: cost, title: "ch. 4: clip threshold"}
checks:
  - text: "clip 0.3: LSTM vs no LSTM"
    metric: aoi_mean_s
    of: {policy: mf_hppo_clip03}
    against: {policy: no_lstm_clip03}
    expect: lower
