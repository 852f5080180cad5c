# Thesis ch. 3, Fig. "learning": MADRL-SA's training with learning rates 1e-1, 1e-2, 1e-3 and
# 5e-4. Claim: 1e-3 and 5e-4 converge; the large rates settle in a local optimum (a higher
# cost). The quick version on the demo scenario is demo_learning_rates.yaml.
name: ch3_learning_rates
thesis: "ch. 3, Fig. learning (learning rates)"
claim: >-
  The cost decreases and converges with lr=1e-3 and lr=5e-4; with lr=1e-1 and lr=1e-2 the
  algorithm may converge to a local optimum.
scenario: madrl_sa_paper
policies:
  - {name: lr_1e-1, algo: madrl_sa, episodes: 1000, config: {learning_rate: 1.0e-1}}
  - {name: lr_1e-2, algo: madrl_sa, episodes: 1000, config: {learning_rate: 1.0e-2}}
  - {name: lr_1e-3, algo: madrl_sa, episodes: 1000, config: {learning_rate: 1.0e-3}}
  - {name: lr_5e-4, algo: madrl_sa, episodes: 1000, config: {learning_rate: 5.0e-4}}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: curve, y: cost, title: "ch. 3: MADRL-SA learning rates"}
checks:
  - text: "lr 1e-3 vs 1e-1"
    metric: packet_loss
    of: {policy: lr_1e-3}
    against: {policy: lr_1e-1}
    expect: lower
  - text: "lr 5e-4 vs 1e-2"
    metric: packet_loss
    of: {policy: lr_5e-4}
    against: {policy: lr_1e-2}
    expect: lower
