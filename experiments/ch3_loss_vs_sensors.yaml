# Thesis ch. 3, Fig. "network": packet loss against the number of sensors J = 20..120 for
# MADRL-SA at I=5 and I=10 and the heuristics. Claim: at J=100, MADRL-SA is below CHSA by
# about 21 % (I=5) and 40 % (I=10).
name: ch3_loss_vs_sensors
thesis: "ch. 3, Fig. network (packet loss vs J, D=40)"
claim: >-
  MADRL-SA with I=5 and I=10 achieves a lower network cost than CHSA; at J=100 its packet
  loss is lower than CHSA's by around 21 % (I=5) and 40 % (I=10).
scenario: madrl_sa_paper
sweep:
  sensors.count: [20, 40, 60, 80, 100, 120]
  fleet.count: [5, 10]
policies:
  - {name: madrl_sa, algo: madrl_sa, episodes: 1000}
  - {name: chsa, heuristic: chsa}
  - {name: rsa, heuristic: rsa}
  - {name: lqca, heuristic: lqca}
seeds: [0, 1, 2]
evaluation: {episodes: 16, seed: 1000}
figure: {kind: line, x: sensors.count, y: packet_loss, series: [policy, fleet.count],
         title: "ch. 3: packet loss vs J"}
checks:
  - text: "J=100, I=5: MADRL-SA vs CHSA"
    metric: packet_loss
    of: {policy: madrl_sa, sensors.count: 100, fleet.count: 5}
    against: {policy: chsa, sensors.count: 100, fleet.count: 5}
    thesis_change_pct: -21
  - text: "J=100, I=10: MADRL-SA vs CHSA"
    metric: packet_loss
    of: {policy: madrl_sa, sensors.count: 100, fleet.count: 10}
    against: {policy: chsa, sensors.count: 100, fleet.count: 10}
    thesis_change_pct: -40
