# Thesis ch. 3, Fig. "learning", quick version: the same four learning rates on the demo
# scenario (I=3, J=30, 120 s episodes), 300 training episodes and two seeds: about 45 CPU
# minutes, the one experiment that runs at full budget on a 2-core machine in a session.
# The thesis' setting is ch3_learning_rates.yaml.
name: demo_learning_rates
thesis: "ch. 3, Fig. learning (learning rates), on the demo scenario (I=3, J=30)"
claim: >-
  The cost decreases and converges with lr=1e-3 and lr=5e-4; with lr=1e-1 and lr=1e-2 the
  algorithm may converge to a local optimum.
scenario: demo
policies:
  - {name: lr_1e-1, algo: madrl_sa, episodes: 300, config: {learning_rate: 1.0e-1}}
  - {name: lr_1e-2, algo: madrl_sa, episodes: 300, config: {learning_rate: 1.0e-2}}
  - {name: lr_1e-3, algo: madrl_sa, episodes: 300, config: {learning_rate: 1.0e-3}}
  - {name: lr_5e-4, algo: madrl_sa, episodes: 300, config: {learning_rate: 5.0e-4}}
seeds: [0, 1]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: curve, y: cost, title: "demo: MADRL-SA learning rates"}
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
