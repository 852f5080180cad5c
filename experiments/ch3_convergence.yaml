# Thesis ch. 3, Fig. "agent": convergence of MADRL-SA with I=10 at low and high SNR, and
# DRL-SA. Claim: high SNR converges lowest (less overflow and less fading), low SNR still
# below DRL-SA, which has the highest cost. The thesis gives no SNR values: low SNR here is
# the sensors' maximum transmit power cut from 100 mW to 10 mW (10 dB less SNR).
name: ch3_convergence
thesis: "ch. 3, Fig. agent (convergence, I=10, low and high SNR, DRL-SA)"
claim: >-
  MADRL-SA with I=10 and high SNR shows the best performance; with low SNR it still
  outperforms DRL-SA, which has the highest network cost.
scenario: madrl_sa_paper
sweep:
  channel.p_max_w: [0.01, 0.1]
policies:
  - {name: madrl_sa, algo: madrl_sa, episodes: 1000}
  - {name: drl_sa, algo: drl_sa, episodes: 1000}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: curve, y: cost, series: [policy, channel.p_max_w], title: "ch. 3: convergence at I=10"}
checks:
  - text: "MADRL-SA, high SNR vs low SNR"
    metric: packet_loss
    of: {policy: madrl_sa, channel.p_max_w: 0.1}
    against: {policy: madrl_sa, channel.p_max_w: 0.01}
    expect: lower
  - text: "MADRL-SA at low SNR vs DRL-SA"
    metric: packet_loss
    of: {policy: madrl_sa, channel.p_max_w: 0.01}
    against: {policy: drl_sa, channel.p_max_w: 0.01}
    expect: lower
